"""GPU pass times: per pass, per preset, how they scale, and what each effect costs.

    python benchmarks/times.py passes     # per-pass times of the defaults, 512x512 and 1920x1080, 7 runs
    python benchmarks/times.py presets    # every preset at every AO resolution, 1920x1080, 5 runs (~15 min on lavapipe)
    python benchmarks/times.py scaling    # against pixels, taps and triangles (~1.5 min on a quiet 2-core lavapipe)
    python benchmarks/times.py effects    # each effect on and off, 1024x1024, 7 runs
    python benchmarks/times.py PART --quick          # tiny sizes, 1 run, output to a temporary folder
    python benchmarks/times.py presets --out $OUT/preset_times.json   # on a lent device machine

Every part renders the demo scene (scaling's triangle sweep: a generated grid) and
times its passes with timestamp queries (AOResult.times_ms), after warm-up renders
(the first dispatch of a pipeline includes shader compilation).  Each writes JSON
with the run's record (command, commit, adapter, CPUs, load, date); a default run
writes the committed results, which benchmarks/tables.py turns into the docs' tables:

passes   benchmarks/results/pass_times.json: the median and minimum over --runs of
         each pass that ran (G-buffer, downsample, HBAO, all blur dispatches,
         upsample) and the whole call's wall time (passes and read-back of the AO;
         the mesh is uploaded once beforehand).
presets  benchmarks/results/preset_times.json: the defaults and each preset (layers
         as the preset has it: 'auto' probes the demo scene and marches two layers
         there) at each resolution: the median and minimum of each pass's time and of
         the whole call's wall time, and the layers and resolution the render used.
         The table the speed issue asks of a real GPU.
scaling  benchmarks/results/scaling.json and docs/img/scaling.png: three sweeps, each
         interleaved (every round renders every point once, after compiling each
         point's shaders at 16x16, so load changes on a shared machine spread over
         all points instead of biasing one end); medians and minima per point.
           pixels:    256^2 .. 4096x2160, the default settings (blur on): every pass.
           taps:      directions x steps over a grid at 512^2, blur off: the HBAO pass.
           triangles: a wavy grid mesh of 1e3 .. 5e6 triangles, uploaded once, drawn
                      from three views at 512^2: the G-buffer pass.
         Fits: log-log slopes (numpy.polyfit on the medians).  HBAO work is pixels x
         taps only where every pixel marches every step: n_steps = min(steps,
         floor(r_px)) with r_px the radius projected to pixels (proportional to the
         image height, clamped at max_radius_px), and background pixels or r_px < 1
         leave early.  So the sweep also counts the taps actually issued (the twin's
         per-pixel n_steps on the rendered G-buffer: directions x sum of n_steps) and
         fits against those too.
effects  benchmarks/results/effects_cost.json and .md: the HBAO or blur pass time
         with each effect on and off (default Settings otherwise), alternating on/off
         runs after 2 warm-up runs each; medians and minima.

Without timestamp queries, passes and presets keep only the wall times; scaling
and effects refuse to run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
from pathlib import Path

import _bench  # benchmarks/_bench.py: benchmarks/ is on sys.path when this runs as a script
import numpy as np
import trimesh

import hbao_wgpu as hb
from hbao_wgpu.camera import Camera, Projection
from hbao_wgpu.gpu import Renderer
from hbao_wgpu.gpu.resources import NOISE_SIZE
from hbao_wgpu.noise import noise_texture
from hbao_wgpu.params import gpu_constants, hbao_constants
from hbao_wgpu.settings import PRESETS, RESOLUTIONS
from hbao_wgpu.validation import twin


def _sizes(text: str) -> list[tuple[int, ...]]:
    """'WxH,WxH' -> [(W, H), ...]."""
    return [tuple(int(v) for v in size.lower().split("x")) for size in text.split(",")]


# --- passes: per-pass times of the defaults -------------------------------------------

# every pass a mesh render may run (0 for one that did not)
PASS_NAMES = ("gbuffer", "linearize_depth", "downsample", "hbao", "blur", "upsample")


def measure_passes(renderer: Renderer, width: int, height: int, runs: int, settings: hb.Settings) -> dict:
    scene, cam = hb.demo_scene(), hb.demo_camera(width, height)
    mesh = renderer.upload(scene)
    for _ in range(2):
        renderer.render(mesh, cam, settings)
    rows = [renderer.render(mesh, cam, settings) for _ in range(runs)]
    out = {"width": width, "height": height, "runs": runs}
    for key in PASS_NAMES:
        vals = [r.times_ms.get(key, 0.0) for r in rows] if renderer.has_timestamps else []
        out[f"{key}_ms_median"] = statistics.median(vals) if vals else None
        out[f"{key}_ms_min"] = min(vals) if vals else None
    out["wall_ms_median"] = statistics.median(r.wall_ms for r in rows)
    return out


def run_passes(args, argv) -> dict:
    if args.quick:
        args.sizes, args.runs = "64x64", 1
    r = Renderer(reads=args.reads)
    doc = _bench.run_record("times.py", argv, r)
    print(f"adapter: {doc['adapter'].get('device')} ({doc['adapter'].get('backend_type')})", flush=True)
    settings = hb.Settings() if args.resolution is None else hb.Settings(resolution=args.resolution)
    results = []
    for w, h in _sizes(args.sizes):
        row = measure_passes(r, w, h, args.runs, settings)
        results.append(row)
        ran = [k for k in PASS_NAMES if row[f"{k}_ms_median"]]
        print(
            f"{w}x{h}: "
            + ", ".join(f"{k} {row[f'{k}_ms_median']:.2f} ms" for k in ran)
            + f" (medians of {args.runs}); wall {row['wall_ms_median']:.1f} ms"
        )
    doc.update(settings=settings.__dict__, results=results)
    return doc


# --- presets: every preset at every AO resolution -------------------------------------


def settings_table() -> dict[str, hb.Settings]:
    """'NAME/RESOLUTION' -> Settings: the defaults and every preset at every resolution."""
    out = {}
    for res in RESOLUTIONS:
        out[f"defaults/{res}"] = hb.Settings(resolution=res)
        for name in PRESETS:
            if name != "custom":
                out[f"{name}/{res}"] = hb.Settings.preset(name, resolution=res)
    return out


def measure_preset(renderer: Renderer, mesh, camera: hb.Camera, settings: hb.Settings, runs: int) -> dict:
    for _ in range(2):
        renderer.render(mesh, camera, settings)
    got = [renderer.render(mesh, camera, settings) for _ in range(runs)]
    passes = sorted({k for r in got for k in r.times_ms})
    row: dict = {"layers": got[-1].layers, "resolution": got[-1].resolution}
    row["passes_ms"] = {k: _bench.stats([r.times_ms.get(k, 0.0) for r in got]) for k in passes}
    row["gpu_ms_median"] = statistics.median(sum(r.times_ms.values()) for r in got)
    row["wall_ms"] = _bench.stats([r.wall_ms for r in got])
    return row


def run_presets(args, argv) -> dict:
    if args.quick:
        args.size, args.runs = "64x64", 1
    table = settings_table()
    if args.only:
        keys = args.only.split(",")
        if unknown := sorted(set(keys) - set(table)):
            raise SystemExit(f"--only: unknown {unknown}; choose from {sorted(table)}")
        table = {k: table[k] for k in keys}
    ((w, h),) = _sizes(args.size)
    renderer = Renderer(reads=args.reads)
    doc = _bench.run_record("times.py", argv, renderer)
    print(f"adapter: {doc['adapter'].get('device')} ({doc['adapter'].get('backend_type')})", flush=True)
    mesh, cam = renderer.upload(hb.demo_scene()), hb.demo_camera(w, h)
    rows = []
    for key, s in table.items():
        row = {"setting": key, "size": f"{w}x{h}", **measure_preset(renderer, mesh, cam, s, args.runs)}
        rows.append(row)
        hbao = row["passes_ms"].get("hbao", {}).get("median", float("nan"))
        print(
            f"{key:17s} layers {row['layers']}: hbao {hbao:9.2f} ms, all passes {row['gpu_ms_median']:9.2f} ms, "
            f"call {row['wall_ms']['median']:9.2f} ms (median of {args.runs})",
            flush=True,
        )
    doc.update(scene="demo_scene / demo_camera, each setting as given (blur and layers its own)", results=rows)
    return doc


# --- scaling: against pixels, taps and triangles --------------------------------------

SCALING_PASSES = ("gbuffer", "hbao", "blur")  # a mesh render has no linearize_depth: the G-buffer pass writes view z
SCALING_FULL = dict(
    pixels=[(256, 256), (512, 512), (1024, 1024), (1920, 1080), (2560, 1440), (4096, 2160)],
    directions=(4, 8, 16, 32),
    steps=(2, 4, 8, 16, 32),
    taps_size=(512, 512),
    triangles=(1_000, 10_000, 100_000, 1_000_000, 5_000_000),
    tri_size=(512, 512),
    runs=3,
)
SCALING_QUICK = dict(
    pixels=[(32, 32), (64, 64), (96, 96)],
    directions=(4, 8),
    steps=(2, 4),
    taps_size=(64, 64),
    triangles=(1_000, 10_000),
    tri_size=(64, 64),
    runs=1,
)
WARM_SIZE = (16, 16)  # where each sweep's pipelines are compiled before timing
# The G-buffer sweep keeps the compute passes as cheap as the settings allow.
TRI_SETTINGS = hb.Settings(directions=4, steps=1, blur="none", resolution="full")


def _line(x, y) -> tuple[float, float]:
    slope, icpt = np.polyfit(np.log10(np.asarray(x, float)), np.log10(np.asarray(y, float)), 1)
    return float(slope), float(icpt)


def fit(rows: list[dict], x: str, y: str) -> dict:
    """Log-log least-squares lines through (row[x], row[y] median) and (row[x], row[y]
    min): time ~ x^slope.  On a shared CPU other jobs only ever add time, so the
    minima's slope is the less disturbed one."""
    xs = [r[x] for r in rows]
    slope, icpt = _line(xs, [r[y]["median"] for r in rows])
    slope_min, _ = _line(xs, [r[y]["min"] for r in rows])
    return {"slope": slope, "log10_intercept": icpt, "slope_of_minima": slope_min, "points": len(rows)}


def rounds(points: list, runs: int, measure, warm) -> list[list]:
    """warm(point) once for every point (it compiles the point's pipelines at a tiny
    size, so no timed round pays for compilation), then measure(point) for every
    point, round after round; returns per point the list of its `runs` measurements."""
    for pt in points:
        warm(pt)
    out = [[] for _ in points]
    for _ in range(runs):
        for k, pt in enumerate(points):
            out[k].append(measure(pt))
    return out


def gbuffer(renderer: Renderer, mesh, camera: Camera) -> np.ndarray:
    """The (H, W, 4) G-buffer of the default depth encoding (the only one swept)."""
    return renderer.render(mesh, camera, hb.Settings(blur="none", resolution="full"), intermediates=True).gbuffer


def issued_taps(g: np.ndarray, camera: Camera, settings: hb.Settings) -> dict:
    """The taps the HBAO pass issues at most for these settings: per marching pixel
    directions x n_steps (twin.marching_pixels: background, the r_px < 1 early-out
    and the r_px clamp as in hbao.wgsl), summed; a march that leaves the image
    stops earlier still."""
    p = gpu_constants(settings, Projection.from_camera(camera), camera.width, camera.height)
    c = hbao_constants(settings, NOISE_SIZE)
    zbuf = twin.linearize_depth(g, p, settings.depth_encoding)
    noise = noise_texture(settings.noise, NOISE_SIZE, settings.noise_seed).astype(np.float32)
    px = twin.marching_pixels(g, zbuf, noise, p, c)
    n = camera.width * camera.height
    return {
        "taps_issued": int(settings.directions * px.n_steps.sum()),
        "marching_fraction": len(px.n_steps) / n,
        "mean_n_steps": float(px.n_steps.mean()) if len(px.n_steps) else 0.0,
    }


def _times(rows: list[dict], key: str) -> list[float]:
    return [r[key] for r in rows]


def sweep_pixels(renderer: Renderer, mesh, sizes, runs: int) -> dict:
    """Every pass against pixel count, default settings."""
    s = hb.Settings(resolution="full")  # per-pixel costs: every pass at the image size
    renderer.resources.targets.size = max(renderer.resources.targets.size, len(sizes))  # keep every size's textures
    cams = {size: hb.demo_camera(*size) for size in sizes}
    warm = hb.demo_camera(*WARM_SIZE)
    per = rounds(
        sizes,
        runs,
        lambda size: renderer.render(mesh, cams[size], s).times_ms,
        lambda _: renderer.render(mesh, warm, s),
    )
    rows = []
    for size, ms in zip(sizes, per, strict=True):
        row = {"width": size[0], "height": size[1], "pixels": size[0] * size[1]}
        row.update({k: _bench.stats([m.get(k, 0.0) for m in ms]) for k in SCALING_PASSES})
        row.update(issued_taps(gbuffer(renderer, mesh, cams[size]), cams[size], s))
        rows.append(row)
        ms = ", ".join(f"{k} {row[k]['median']:.1f}" for k in SCALING_PASSES)
        print(f"{size[0]}x{size[1]}: {ms} ms (medians)")
    fits = {k: fit(rows, "pixels", k) for k in SCALING_PASSES}
    fits["hbao_vs_taps_issued"] = fit(rows, "taps_issued", "hbao")
    big = [r for r in rows if r["pixels"] >= 512**2]
    if len(big) >= 2:
        fits["hbao_from_512x512"] = fit(big, "pixels", "hbao")
    return {"settings": s.__dict__, "rows": rows, "fits": fits}


def sweep_taps(renderer: Renderer, mesh, size, directions, steps, runs: int) -> dict:
    """The HBAO pass against directions x steps at one size, blur off."""
    cam = hb.demo_camera(*size)
    grid = [(d, n) for d in directions for n in steps]
    settings = {pt: hb.Settings(directions=pt[0], steps=pt[1], blur="none", resolution="full") for pt in grid}
    warm = hb.demo_camera(*WARM_SIZE)
    per = rounds(
        grid,
        runs,
        lambda pt: renderer.render(mesh, cam, settings[pt]).times_ms["hbao"],
        lambda pt: renderer.render(mesh, warm, settings[pt]),
    )
    rows, g = [], gbuffer(renderer, mesh, cam)
    for (d, n), ms in zip(grid, per, strict=True):
        row = {"directions": d, "steps": n, "taps": d * n, "hbao": _bench.stats(ms)}
        row.update(issued_taps(g, cam, settings[(d, n)]))
        rows.append(row)
        print(
            f"d{d:<2d} s{n:<2d}: hbao {row['hbao']['median']:.1f} ms, taps issued/pixel "
            f"{row['taps_issued'] / (size[0] * size[1]):.1f} (nominal {d * n})"
        )
    fits = {
        "hbao_vs_taps": fit(rows, "taps", "hbao"),
        "hbao_vs_taps_issued": fit(rows, "taps_issued", "hbao"),
    }
    fits["hbao_linear_model"] = cost_model(rows)
    for d in directions:
        sub = [r for r in rows if r["directions"] == d]
        fits[f"hbao_vs_steps_at_d{d}"] = fit(sub, "steps", "hbao")
    for n in steps:
        sub = [r for r in rows if r["steps"] == n]
        fits[f"hbao_vs_directions_at_s{n}"] = fit(sub, "directions", "hbao")
    return {"width": size[0], "height": size[1], "blur": "none", "rows": rows, "fits": fits}


def cost_model(rows: list[dict]) -> dict:
    """hbao_ms = fixed + per_direction * directions + per_tap * taps (medians), fitted
    by least squares on relative errors (the timings' noise is proportional to them):
    a per-pixel cost paid once, one per direction (its tangent and setup), one per
    sample.  A log-log slope in steps below 1 is the per-direction part showing."""
    a = np.array([[1.0, r["directions"], r["taps"]] for r in rows])
    y = np.array([r["hbao"]["median"] for r in rows])
    coef, *_ = np.linalg.lstsq(a / y[:, None], np.ones_like(y), rcond=None)
    return {
        "fixed_ms": float(coef[0]),
        "per_direction_ms": float(coef[1]),
        "per_tap_ms": float(coef[2]),
        "rms_relative_residual": float(np.sqrt(np.mean(((a @ coef - y) / y) ** 2))),
    }


def grid_mesh(triangles: int) -> trimesh.Trimesh:
    """A wavy square grid (4 x 4 units, heights up to 0.3) of about `triangles` triangles."""
    n = max(1, round(np.sqrt(triangles / 2)))  # quads per side; 2 triangles each
    u = np.linspace(-2.0, 2.0, n + 1)
    x, z = np.meshgrid(u, u)
    y = 0.15 * (np.sin(3 * x) * np.cos(2 * z) + 1)
    verts = np.stack([x, y, z], -1).reshape(-1, 3)
    i = np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]
    a, b, c, d = i, i + 1, i + n + 1, i + n + 2
    faces = np.concatenate([np.stack([a, c, b], -1), np.stack([b, c, d], -1)], 0).reshape(-1, 3)
    return trimesh.Trimesh(verts, faces, process=False)


def tri_cameras(size) -> list[Camera]:
    """Three views that each see the whole grid (so frustum culling removes nothing)."""
    eyes = ((0.0, 5.0, 5.0), (5.0, 3.0, 0.0), (-3.0, 6.0, -3.0))
    return [
        Camera(eye=e, target=(0, 0, 0), fov_y_deg=60.0, near=0.1, far=30.0, width=size[0], height=size[1]) for e in eyes
    ]


def sweep_triangles(renderer: Renderer, counts, size, runs: int) -> dict:
    """The G-buffer pass against triangle count: each mesh uploaded once, drawn from every view."""
    meshes = {c: renderer.upload(grid_mesh(c)) for c in counts}
    cams = tri_cameras(size)
    points = [(c, v) for c in counts for v in range(len(cams))]
    per = rounds(
        points,
        runs,
        lambda pt: renderer.render(meshes[pt[0]], cams[pt[1]], TRI_SETTINGS).times_ms["gbuffer"],
        lambda pt: renderer.render(meshes[pt[0]], cams[pt[1]], TRI_SETTINGS) if pt == points[0] else None,
    )
    rows = []
    for c in counts:
        ms = [m for (cc, _), vals in zip(points, per, strict=True) if cc == c for m in vals]
        tris = meshes[c].index_count // 3
        rows.append({"requested": c, "triangles": tris, "views": len(cams), "gbuffer": _bench.stats(ms)})
        print(f"{tris:>9d} triangles: gbuffer {rows[-1]['gbuffer']['median']:.2f} ms (median over views and rounds)")
    fits = {"gbuffer_vs_triangles": fit(rows, "triangles", "gbuffer")}
    big = [r for r in rows if r["triangles"] >= 100_000]
    if len(big) >= 2:
        fits["gbuffer_vs_triangles_from_1e5"] = fit(big, "triangles", "gbuffer")
    return {"width": size[0], "height": size[1], "settings": TRI_SETTINGS.__dict__, "rows": rows, "fits": fits}


def plot(results: dict, path: Path) -> None:
    """Three log-log panels: passes vs pixels, HBAO vs taps, G-buffer vs triangles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 4.6))
    px = results["pixels"]
    for k in SCALING_PASSES:
        slope = px["fits"][k]["slope"]
        ax[0].loglog(
            _times(px["rows"], "pixels"), [r[k]["median"] for r in px["rows"]], "o-", label=f"{k} ({slope:.2f})"
        )
    ax[0].set(xlabel="pixels", ylabel="GPU time, ms (median)", title="passes vs pixel count (slope)")
    tp = results["taps"]
    for d in sorted({r["directions"] for r in tp["rows"]}):
        sub = [r for r in tp["rows"] if r["directions"] == d]
        ax[1].loglog(_times(sub, "taps"), [r["hbao"]["median"] for r in sub], "o-", label=f"{d} directions")
    ax[1].set(
        xlabel="taps = directions x steps", ylabel="HBAO pass, ms", title=f"HBAO vs taps ({tp['width']}x{tp['height']})"
    )
    tr = results["triangles"]
    ax[2].loglog(_times(tr["rows"], "triangles"), [r["gbuffer"]["median"] for r in tr["rows"]], "o-")
    ax[2].set(
        xlabel="triangles",
        ylabel="G-buffer pass, ms",
        title=f"G-buffer vs triangles (slope {tr['fits']['gbuffer_vs_triangles']['slope']:.2f})",
    )
    for a in ax:
        (x0, x1), line = a.get_xlim(), a.get_lines()[-1]
        y0 = line.get_ydata()[0] / line.get_xdata()[0] * x0
        a.plot([x0, x1], [y0, y0 * x1 / x0], "k--", lw=0.8, alpha=0.5, label="slope 1")
        a.grid(True, which="both", alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


def run_scaling(args, argv) -> dict:
    cfg = dict(SCALING_QUICK if args.quick else SCALING_FULL)
    if args.runs is not None:
        cfg["runs"] = args.runs
    committed = args.out_path.resolve() == (_bench.RESULTS / "scaling.json").resolve()
    png = (
        Path(args.plot)
        if args.plot
        else (_bench.ROOT / "docs" / "img" / "scaling.png" if committed else args.out_path.with_suffix(".png"))
    )
    renderer = Renderer()
    _bench.require_timestamps(renderer)
    doc = _bench.run_record("times.py", argv, renderer)
    mesh = renderer.upload(hb.demo_scene())
    results = {
        "pixels": sweep_pixels(renderer, mesh, cfg["pixels"], cfg["runs"]),
        "taps": sweep_taps(renderer, mesh, cfg["taps_size"], cfg["directions"], cfg["steps"], cfg["runs"]),
        "triangles": sweep_triangles(renderer, cfg["triangles"], cfg["tri_size"], cfg["runs"]),
    }
    plot(results, png)
    doc.update(runs=cfg["runs"], plot=str(png), results=results)
    return doc


# --- effects: each effect on and off --------------------------------------------------

BASE = hb.Settings(blur="none")

# (effect, pass measured, settings with it on, settings with it off, note)
PAIRS = [
    ("rotate", "hbao", BASE, BASE.replace(rotate=False), "per-pixel rotation of the direction set"),
    ("jitter", "hbao", BASE, BASE.replace(jitter=False), "per-pixel offset of the first step"),
    ("snap", "hbao", BASE, BASE.replace(snap=False), "snap samples to texel centres"),
    ("attenuation", "hbao", BASE, BASE.replace(attenuation=False), "W(r) = 1 - r^2/R^2"),
    ("noise (blue vs none)", "hbao", BASE, BASE.replace(noise="none"), "none also compiles out rotation and jitter"),
    (
        "rotate+jitter code only",
        "hbao",
        "forced",
        BASE.replace(noise="none"),
        "'none' noise with ROTATE/JITTER forced on: same samples, same image, only the code differs",
    ),
    ("estimator gtao (vs hbao)", "hbao", BASE.replace(estimator="gtao"), BASE, "a choice, not on/off"),
    ("blur gaussian k=2", "blur", hb.Settings(blur="gaussian", blur_passes=2), BASE, "4 dispatches of 5 taps"),
    (
        "blur gaussian_wide k=2",
        "blur",
        hb.Settings(blur="gaussian_wide", blur_passes=2),
        BASE,
        "2 dispatches of 11 taps",
    ),
    (
        "blur bilateral k=2",
        "blur",
        hb.Settings(blur="bilateral", blur_passes=2),
        BASE,
        "2 dispatches of 11 taps with depth weights",
    ),
]
FEWEST = hb.Settings(rotate=False, jitter=False, snap=False, attenuation=False, noise="none", blur="none")
ALL = hb.Settings(rotate=True, jitter=True, snap=True, attenuation=True, noise="blue", blur="bilateral", blur_passes=2)


EFFECT_PASSES = ("gbuffer", "linearize_depth", "hbao", "blur")


def render_times(r, mesh, cam, s):
    """GPU ms per pass; a pass that did not run counts 0."""
    if s == "forced":
        with r.force_constants("hbao", ROTATE=1, JITTER=1):
            t = r.render(mesh, cam, BASE.replace(noise="none")).times_ms
    else:
        t = r.render(mesh, cam, s).times_ms
    return {k: t.get(k, 0.0) for k in EFFECT_PASSES}


def pair(r, mesh, cam, a, b, runs):
    ta, tb = [], []
    for _ in range(2):
        render_times(r, mesh, cam, a), render_times(r, mesh, cam, b)
    for _ in range(runs):
        ta.append(render_times(r, mesh, cam, a))
        tb.append(render_times(r, mesh, cam, b))
    med = lambda ts: {k: float(np.median([t[k] for t in ts])) for k in ts[0]}
    low = lambda ts: {k + "_min": float(np.min([t[k] for t in ts])) for k in ts[0]}
    return {**med(ta), **low(ta)}, {**med(tb), **low(tb)}


def effects_markdown(doc: dict) -> str:
    """The effects part's tables (benchmarks/results/effects_cost.md beside its JSON)."""
    size, runs, rows, totals = doc["size"], doc["runs"], doc["rows"], doc["totals"]
    md = [
        f"# Effect cost on {doc['adapter_name']}, {doc['cpu_count']} CPU cores",
        "",
        f"Demo scene at {size}x{size}; GPU pass time from timestamp queries, median of "
        f"{runs} alternating runs after warm-up (min in brackets: lavapipe runs on the CPU, so "
        f"other load on the machine inflates single runs). Reproduce: `XDG_RUNTIME_DIR=/tmp python "
        f"benchmarks/times.py effects --size {size}`.",
        "",
        "| effect | pass | on, median [min] (ms) | off, median [min] (ms) | off / on (medians) | note |",
        "| --- | --- | ---: | ---: | ---: | --- |",
    ]
    for row in rows:
        md.append(
            f"| {row['effect']} | {row['pass_']} | {row['on_ms']:.1f} [{row['on_min_ms']:.1f}] | "
            f"{row['off_ms']:.1f} [{row['off_min_ms']:.1f}] | {row['off_ms'] / row['on_ms']:.2f} | {row['note']} |"
        )
    md += [
        "",
        "| settings | gbuffer (ms) | hbao (ms) | blur (ms) | total (ms) |",
        "| --- | ---: | ---: | ---: | ---: |",
    ]
    for k, label in (
        ("fewest_effects", "fewest effects: rotate/jitter/snap/attenuation off, noise none, blur none"),
        ("all_effects", "all effects: all on, blue noise, bilateral blur k=2"),
    ):
        t = totals[k]
        md.append(f"| {label} | {t['gbuffer']:.1f} | {t['hbao']:.1f} | {t['blur']:.1f} | {t['total']:.1f} |")
    return "\n".join(md) + "\n"


def run_effects(args, argv) -> dict:
    if args.quick:
        args.size, args.runs = 64, 1
    r = Renderer()
    _bench.require_timestamps(r)
    doc = _bench.run_record("times.py", argv, r)
    mesh, cam = hb.demo_scene(), hb.demo_camera(args.size, args.size)
    rows = []
    for name, pas, on, off, note in PAIRS:
        t_on, t_off = pair(r, mesh, cam, on, off, args.runs)
        rows.append(
            dict(
                effect=name,
                pass_=pas,
                on_ms=t_on[pas],
                off_ms=t_off[pas],
                on_min_ms=t_on[pas + "_min"],
                off_min_ms=t_off[pas + "_min"],
                note=note,
            )
        )
        print(f"{name:28s} {pas:5s} on {t_on[pas]:8.2f} ms  off {t_off[pas]:8.2f} ms", flush=True)
    t_all, t_few = pair(r, mesh, cam, ALL, FEWEST, args.runs)
    tot = lambda t: sum(t[k] for k in EFFECT_PASSES)
    totals = {"all_effects": dict(t_all, total=tot(t_all)), "fewest_effects": dict(t_few, total=tot(t_few))}
    print("totals", totals)
    info = r.adapter_info
    doc.update(
        size=args.size,
        runs=args.runs,
        scene="demo_scene / demo_camera",
        adapter_name=f"{info.get('device')} ({info.get('description')})",
        rows=rows,
        totals=totals,
        all_effects_settings=repr(ALL),
        fewest_effects_settings=repr(FEWEST),
    )
    return doc


# --- the command line -----------------------------------------------------------------

#: part -> (its committed results file, its function)
PARTS = {
    "passes": ("pass_times.json", run_passes),
    "presets": ("preset_times.json", run_presets),
    "scaling": ("scaling.json", run_scaling),
    "effects": ("effects_cost.json", run_effects),
}


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="part", required=True)
    parts = {}
    for name, (results, _) in PARTS.items():
        p = parts[name] = sub.add_parser(name, help=f"writes benchmarks/results/{results}")
        p.add_argument("--quick", action="store_true", help="smoke run: tiny sizes, 1 run, to a temporary folder")
        p.add_argument("--out", default=None, help=f"JSON path (default benchmarks/results/{results})")
    parts["passes"].add_argument("--sizes", default="512x512,1920x1080", help="WxH,WxH,...")
    parts["passes"].add_argument("--runs", type=int, default=7)
    parts["passes"].add_argument("--resolution", choices=RESOLUTIONS, help="default: Settings()'s")
    parts["presets"].add_argument("--size", default="1920x1080", help="WxH")
    parts["presets"].add_argument("--runs", type=int, default=5)
    parts["presets"].add_argument("--only", default=None, help="comma-separated NAME/RESOLUTION keys (default: all)")
    parts["scaling"].add_argument("--runs", type=int, default=None, help="measured rounds per sweep (default 3)")
    parts["scaling"].add_argument(
        "--plot", default=None, help="PNG path (default docs/img/scaling.png, or beside a non-default --out)"
    )
    parts["effects"].add_argument("--size", type=int, default=1024, help="image side")
    parts["effects"].add_argument("--runs", type=int, default=7)
    for name in ("passes", "presets"):
        _bench.add_reads_option(parts[name])
    args = ap.parse_args(argv)
    if args.runs is not None and args.runs < 1:
        parts[args.part].error(f"--runs must be at least 1, got {args.runs}")
    args.out_path = _bench.out_path(args.out, args.quick, PARTS[args.part][0])
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")
    doc = PARTS[args.part][1](args, argv)
    if args.part == "effects":
        md = args.out_path.with_suffix(".md")
        md.parent.mkdir(parents=True, exist_ok=True)
        md.write_text(effects_markdown(doc))
        print(f"wrote {md}")
    _bench.write_json(args.out_path, doc)  # prints "wrote PATH" last
    return 0


if __name__ == "__main__":
    sys.exit(main())
