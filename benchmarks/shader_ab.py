"""A/B timings in one process on one device: two versions of the shaders, or a
renderer switch off and on (named comparisons), interleaved so load from other
processes hits both alike.

    python benchmarks/shader_ab.py --base HEAD~1            # working tree's shaders against HEAD~1's
    python benchmarks/shader_ab.py --base 5898d76 --size 1920x1080 --runs 9
    python benchmarks/shader_ab.py --base HEAD --set estimator=gtao,steps=2 --only defaults,high
    python benchmarks/shader_ab.py tiles                    # Renderer.tiles off -> on, 1920 x 1080, 5 runs
    python benchmarks/shader_ab.py depth_mips               # Settings.depth_mips off -> on, 1920 x 1080, 5 runs
    python benchmarks/shader_ab.py [tiles|depth_mips] --quick   # tiny sizes, to a temporary folder

Shaders (the default): each version gets its own Renderer whose shader modules are
compiled from that version's wgsl/ folder (the base is read with `git show`); then
the HBAO pass of every setting (the defaults and each preset, blur off) is timed A,
B, A, B, ...: each run renders, then times the HBAO pass alone as
benchmarks/gather_ceiling.py does (after an empty marker pass; GPU time and the
process CPU time of its submit and wait, the steadier of the two on a loaded
machine: lavapipe's threads are this process's).  Reports the median and minimum
per setting and the median of the per-run ratios new / base; writes JSON to --out
(default: a temporary file, so a quick look never overwrites results).  --set gives
every setting those values (Settings fields) in place of its own; --only keeps the
named settings.

tiles: tile lists on and off (Renderer.tiles; Renderer(forms='cpu'|'gpu') picks
them by adapter kind), on scenes that cover less and less of the image: the HBAO
pass, the blur and the upsample (each with its list step; GPU timestamps), all
passes together, and the whole call (wall).  Scenes: the demo (a full frame), a
sphere on a slab near and far (an object on an empty background, as in dataset
renders), and the demo seen from where no part is in view (an empty frame).
`covered`: the share of pixels with a surface; `listed`: the share of tiles each
list holds.  The committed benchmarks/results/tiles_ab.json only for a full default run.

depth_mips: Settings.depth_mips on and off, per setting (the defaults and each
preset): the HBAO pass plus the MIP-chain pass (GPU timestamps) and the whole call
(wall).  The committed benchmarks/results/depth_mips_ab.json only for a full default run.

In the named comparisons each case is rendered off, on, off, on, ... (the first
round warms up); --size, --runs, --out as in benchmarks/_bench.py sized_args.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

REPO = Path(__file__).resolve().parent.parent
if (REPO / "hbao_wgpu").is_dir():
    sys.path.insert(0, str(REPO))  # a source checkout: measure the checkout's package

import hbao_wgpu as hb  # noqa: E402
from hbao_wgpu.gpu import Renderer, request_device, shaders  # noqa: E402
from hbao_wgpu.params import WORKGROUP_SIZE  # noqa: E402
from hbao_wgpu.settings import PRESETS, fields_for_cli  # noqa: E402

sys.path.insert(0, str(REPO / "benchmarks"))
import _bench  # noqa: E402
from gather_ceiling import Ceiling  # noqa: E402  (its HBAO-pass-alone timing)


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
    for path in (REPO / "wgsl").glob("*.wgsl"):  # a pass newer than the base: its shader as it is now
        if not (out / path.name).exists():
            (out / path.name).write_text(path.read_text())
    return out


_OVERRIDE = re.compile(r"^\s*override\s+([A-Za-z_][A-Za-z0-9_]*)", re.MULTILINE)


def has_tile_lists(folder) -> bool:
    """Whether the shaders in `folder` run over tile lists (wgsl/tile_list.wgsl): each of
    the passes that do maps its workgroups through the list under `if TILED`.  (A base
    from git has this checkout's newer files added, tile_list.wgsl among them, so the
    file alone does not tell.)"""
    return all("if TILED {" in (Path(folder) / f).read_text() for f in ("march.wgsl", "blur.wgsl", "upsample.wgsl"))


def renderer_from_shaders(device, folder, settings, mesh, cam, reads: str = "auto", tiles: bool = True):
    """A Renderer (Renderer(reads=...)) whose pipelines for `settings` are built from the
    shaders in `folder`.  Each pipeline gets only the override constants its shader
    declares: an older version lacks the constants added since (wgpu rejects a
    constant the shader does not declare).  Renderer.tiles = `tiles`, and off for
    shaders from before the tile lists (they would read the listed workgroups as the
    image's first ones)."""
    old = shaders.shader_dir
    shaders.shader_dir = lambda: folder
    shaders.shader_source.cache_clear()
    try:
        r = Renderer(device, reads=reads)
        r.tiles = tiles and has_tile_lists(folder)
        declared: dict[str, set] = {}

        def own_constants(p, constants):
            if p.shader not in declared:
                declared[p.shader] = set(_OVERRIDE.findall(shaders.shader_source(p.shader, r.reads)))
            return {k: v for k, v in constants.items() if k in declared[p.shader]}

        r.pipelines.filter_constants = own_constants
        for s in settings:
            r.render(mesh, cam, s)
    finally:
        shaders.shader_dir = old
        shaders.shader_source.cache_clear()
    return r


def _overrides(ap, text: str | None) -> dict:
    """--set NAME=VALUE,...: Settings fields with their command-line types."""
    types = {name: typ for name, typ, _ in fields_for_cli()}
    out: dict = {}
    for item in filter(None, (text or "").split(",")):
        name, _, value = item.partition("=")
        if name not in types or not value:
            ap.error(f"--set: {item!r} is not NAME=VALUE with NAME a Settings field ({', '.join(types)})")
        typ = types[name]
        out[name] = value.lower() in ("1", "true", "yes") if typ is bool else typ(value)
    return out


def timed_settings(only: str | None, overrides: dict | None = None) -> dict:
    """The settings the HBAO pass is timed at: 'defaults' and every preset (or the
    comma-separated names in `only`), with the blur off and one layer unless
    `overrides` (Settings fields) say otherwise: the HBAO pass alone is timed, and a
    preset's layers='auto' would probe in mid-frame.  ValueError for an unknown name."""
    own = {"blur": "none", "layers": 1} | (overrides or {})
    settings = {"defaults": hb.Settings(**own)}
    settings |= {name: hb.Settings.preset(name, **own) for name in PRESETS if name != "custom"}
    if only:
        names = only.split(",")
        if unknown := set(names) - set(settings):
            raise ValueError(f"unknown settings {sorted(unknown)}; choose from {sorted(settings)}")
        settings = {n: settings[n] for n in names}
    return settings


def compare_hbao(renderers: dict, gm, cam, s, runs: int) -> dict:
    """One setting: each run renders with each version (filling the textures), then
    times that version's HBAO pass alone (GPU ms and process CPU ms); ratios are the
    medians of the per-run new / base ratios."""
    t: dict = {f"{k}_{m}": [] for k in renderers for m in ("gpu", "cpu")}
    for _ in range(runs):
        for key, (r, timer) in renderers.items():
            r.render(gm, cam, s)
            gpu, cpu = timer.time_ms(cam, s, "hbao")
            t[f"{key}_gpu"].append(gpu)
            t[f"{key}_cpu"].append(cpu)
    row = {f"{k}_median_ms": float(np.median(v)) for k, v in t.items()}
    row |= {f"{k}_min_ms": float(np.min(v)) for k, v in t.items()}
    for m in ("gpu", "cpu"):
        row[f"ratio_{m}"] = float(np.median(np.divide(t[f"new_{m}"], t[f"base_{m}"])))
    return row


def run_shaders(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default="HEAD", help="git revision of the base shaders (default HEAD)")
    ap.add_argument("--size", default="512x512")
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--out", default=None, help="JSON output (default: a temporary file)")
    ap.add_argument("--set", default=None, help="NAME=VALUE,... Settings fields given to every setting")
    ap.add_argument("--only", default=None, help="comma-separated settings to time (default: all)")
    ap.add_argument("--quick", action="store_true", help="smoke run: 64x64, 1 run, the defaults only")
    _bench.add_reads_option(
        ap, "Renderer(reads=...) of both versions; 'sampled' for a base from before wgsl/reads_*.wgsl"
    )
    args = ap.parse_args(argv)
    if args.quick:
        args.size, args.runs, args.only = "64x64", 1, args.only or "defaults"
    w, h = (int(v) for v in args.size.lower().split("x"))
    try:
        settings = timed_settings(args.only, _overrides(ap, args.set))
    except ValueError as e:
        ap.error(f"--only: {e}")
    device = request_device()
    mesh, cam = hb.demo_scene(), hb.demo_camera(w, h)
    base_dir = _base_dir(args.base)
    # both with the tile lists or both without: the comparison is of the shaders' work
    tiles = has_tile_lists(base_dir)
    if not tiles:
        print("note: the base shaders have no tile lists; both versions run over the whole image")
    base = renderer_from_shaders(device, base_dir, settings.values(), mesh, cam, args.reads, tiles)
    new = renderer_from_shaders(device, REPO / "wgsl", settings.values(), mesh, cam, args.reads, tiles)
    renderers = {"base": (base, Ceiling(base)), "new": (new, Ceiling(new))}
    gm = new.upload(mesh)
    rows = {}
    if any(s.layers == 2 for s in settings.values()):
        # measured: 0.08-0.17 ms where the pass ran 110-145 ms wall (512 px, high), while the
        # one-layer pass reads its wall time; the cause is not known
        print("note: with layers=2 lavapipe's timestamps around the HBAO pass read ~0.1 ms; use the process CPU ratio")
    for name, s in settings.items():
        row = rows[name] = compare_hbao(renderers, gm, cam, s, args.runs)
        print(
            f"{name:9s} base {row['base_gpu_median_ms']:8.2f} ms  new {row['new_gpu_median_ms']:8.2f} ms  "
            f"new/base {row['ratio_gpu']:.3f} (process CPU time: {row['ratio_cpu']:.3f})"
        )
    info = new.adapter_info
    doc = {
        "command": " ".join([sys.executable, *sys.argv]),
        "base": args.base,
        "set": args.set,
        "size": args.size,
        "runs": args.runs,
        "adapter": f"{info.get('device')} ({info.get('backend_type')})",
        "reads": new.reads,
        "cpu_count": os.cpu_count(),
        "load_average": os.getloadavg(),
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "rows": rows,
    }
    out = args.out or tempfile.mkstemp(prefix="shader_ab-", suffix=".json")[1]
    Path(out).write_text(json.dumps(doc, indent=2))
    print(f"wrote {out}")
    return 0


# --- named comparisons: a renderer switch off and on ----------------------------------


def tile_scenes(w: int, h: int) -> dict:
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


def measure_tiles(r: Renderer, mesh, cam, s: hb.Settings, runs: int) -> dict:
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


def run_tiles(argv) -> int:
    """The tiles comparison (shader_ab.py tiles ...)."""
    args, w, h, runs, full = _bench.sized_args(__doc__, argv, 5)
    r = Renderer()
    _bench.require_timestamps(r)
    s = hb.Settings()
    doc = {
        **_bench.run_record("shader_ab.py", ["tiles", *argv], r),
        "size": [w, h],
        "runs": runs,
        "settings": "defaults",
        "rows": {},
    }
    for name, (mesh, cam) in tile_scenes(w, h).items():
        row = doc["rows"][name] = measure_tiles(r, mesh, cam, s, runs)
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


def measure_depth_mips(r: Renderer, mesh, cam, s: hb.Settings, runs: int) -> dict:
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


def run_depth_mips(argv) -> int:
    """The depth_mips comparison (shader_ab.py depth_mips ...)."""
    args, w, h, runs, full = _bench.sized_args(__doc__, argv, 5)
    r = Renderer()
    _bench.require_timestamps(r)
    doc = {**_bench.run_record("shader_ab.py", ["depth_mips", *argv], r), "size": [w, h], "runs": runs, "rows": {}}
    mesh, cam = r.upload(hb.demo_scene()), hb.demo_camera(w, h)
    cases = {"defaults": hb.Settings()} | {n: hb.Settings.preset(n) for n in PRESETS if n != "custom"}
    for name, s in cases.items():
        row = doc["rows"][name] = measure_depth_mips(r, mesh, cam, s, runs)
        q = row["ratio_on_off"]
        print(
            f"{name:9s} hbao+mips off {row['off']['hbao_and_mips_ms']['median']:.1f} ms, "
            f"on {row['on']['hbao_and_mips_ms']['median']:.1f} ms (x{q['hbao_and_mips']:.2f}); "
            f"wall x{q['wall']:.2f}  load {os.getloadavg()[0]:.1f}",
            flush=True,
        )
    _bench.write_json(_bench.out_path(args.out, not full, "depth_mips_ab.json"), doc)
    return 0


#: the named comparisons: name -> its function of the remaining arguments
COMPARISONS = {"tiles": run_tiles, "depth_mips": run_depth_mips}


def main(argv=None) -> int:
    words = sys.argv[1:] if argv is None else list(argv)
    os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")
    if words[:1] and words[0] in COMPARISONS:
        return COMPARISONS[words[0]](words[1:])
    return run_shaders(words)


if __name__ == "__main__":
    sys.exit(main())
