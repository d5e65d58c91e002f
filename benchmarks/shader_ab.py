"""Two versions of the shaders, timed interleaved in one process on one device.

    python benchmarks/shader_ab.py --base HEAD~1            # working tree against HEAD~1
    python benchmarks/shader_ab.py --base 5898d76 --size 1920x1080 --runs 9

Each version gets its own Renderer whose shader modules are compiled from that
version's wgsl/ folder (the base is read with `git show`); then the HBAO pass of
every setting (the defaults and each preset, blur off) is timed A, B, A, B, ...
(timestamp queries), so load from other processes hits both alike.  Reports the
median and minimum per setting and the ratio new / base of the medians; writes JSON
to --out (default: a temporary file, so a quick look never overwrites results).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
if (REPO / "hbao_wgpu").is_dir():
    sys.path.insert(0, str(REPO))  # a source checkout: measure the checkout's package

import hbao_wgpu as hb  # noqa: E402
from hbao_wgpu.gpu import Renderer, request_device, shaders  # noqa: E402
from hbao_wgpu.settings import PRESETS  # noqa: E402


def _base_dir(rev: str) -> Path:
    out = Path(tempfile.mkdtemp(prefix="wgsl-base-"))
    names = subprocess.run(
        ["git", "ls-tree", "--name-only", f"{rev}:wgsl"], cwd=REPO, check=True, capture_output=True, text=True
    ).stdout.split()
    for name in names:
        text = subprocess.run(
            ["git", "show", f"{rev}:wgsl/{name}"], cwd=REPO, check=True, capture_output=True, text=True
        ).stdout
        (out / name).write_text(text)
    return out


def _renderer(device, folder, settings, mesh, cam):
    """A Renderer whose pipelines for `settings` are built from the shaders in `folder`."""
    old = shaders.shader_dir
    shaders.shader_dir = lambda: folder
    shaders.shader_source.cache_clear()
    try:
        r = Renderer(device)
        for s in settings:
            r.render(mesh, cam, s)
    finally:
        shaders.shader_dir = old
        shaders.shader_source.cache_clear()
    return r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default="HEAD", help="git revision of the base shaders (default HEAD)")
    ap.add_argument("--size", default="512x512")
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--out", default=None, help="JSON output (default: a temporary file)")
    args = ap.parse_args(argv)
    os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")
    w, h = (int(v) for v in args.size.lower().split("x"))
    settings = {"defaults": hb.Settings(blur="none")}
    settings |= {name: hb.Settings.preset(name, blur="none") for name in PRESETS if name != "custom"}
    device = request_device()
    mesh, cam = hb.demo_scene(), hb.demo_camera(w, h)
    base = _renderer(device, _base_dir(args.base), settings.values(), mesh, cam)
    new = _renderer(device, REPO / "wgsl", settings.values(), mesh, cam)
    gm = new.upload(mesh)
    rows = {}
    for name, s in settings.items():
        t = {"base": [], "new": []}
        for _ in range(args.runs):
            for key, r in (("base", base), ("new", new)):
                t[key].append(r.render(gm, cam, s).times_ms["hbao"])
        med = {k: float(np.median(v)) for k, v in t.items()}
        rows[name] = {
            **{f"{k}_median_ms": v for k, v in med.items()},
            **{f"{k}_min_ms": float(np.min(v)) for k, v in t.items()},
            "ratio_new_over_base": med["new"] / med["base"],
        }
        ratio = rows[name]["ratio_new_over_base"]
        print(f"{name:9s} base {med['base']:8.2f} ms  new {med['new']:8.2f} ms  new/base {ratio:.3f}")
    info = new.adapter_info
    doc = {
        "command": " ".join([sys.executable, *sys.argv]),
        "base": args.base,
        "size": args.size,
        "runs": args.runs,
        "adapter": f"{info.get('device')} ({info.get('backend_type')})",
        "cpu_count": os.cpu_count(),
        "load_average": os.getloadavg(),
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "rows": rows,
    }
    out = args.out or tempfile.mkstemp(prefix="shader_ab-", suffix=".json")[1]
    Path(out).write_text(json.dumps(doc, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
