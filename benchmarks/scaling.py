"""How the pass times scale: with pixel count, with taps (directions x steps) and,
for the G-buffer pass, with triangle count.

    python benchmarks/scaling.py            # ~1.5 min on a quiet 2-core lavapipe machine (several on a loaded one)
    python benchmarks/scaling.py --quick    # tiny sizes, 1 round, writes to a temporary folder

Three sweeps on the demo scene (timestamp queries, AOResult.times_ms), each
interleaved: every round renders every point of the sweep once (after compiling each
point's shaders at 16x16), so load changes on a shared machine spread
over all points instead of biasing one end.  Medians and minima per point.

pixels:    256^2 .. 4096x2160, the default settings (blur on): every pass.
taps:      directions x steps over a grid at 512^2, blur off: the HBAO pass.
triangles: a wavy grid mesh of 1e3 .. 5e6 triangles, uploaded once, drawn from
           three views at 512^2: the G-buffer pass.

Fits: log-log slopes (numpy.polyfit on the medians).  HBAO work is pixels x taps
only where every pixel marches every step: n_steps = min(steps, floor(r_px)) with
r_px the radius projected to pixels (proportional to the image height, clamped
at max_radius_px), and background pixels or r_px < 1 leave early.  So the sweep
also counts the taps actually issued (the twin's per-pixel n_steps on the
rendered G-buffer: directions x sum of n_steps) and fits against those too.

Outputs: benchmarks/results/scaling.json and docs/img/scaling.png (three panels).
"""

from __future__ import annotations

import argparse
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
from hbao_wgpu.validation import twin

PASSES = ("gbuffer", "hbao", "blur")  # a mesh render has no linearize_depth: the G-buffer pass writes view z
FULL = dict(
    pixels=[(256, 256), (512, 512), (1024, 1024), (1920, 1080), (2560, 1440), (4096, 2160)],
    directions=(4, 8, 16, 32),
    steps=(2, 4, 8, 16, 32),
    taps_size=(512, 512),
    triangles=(1_000, 10_000, 100_000, 1_000_000, 5_000_000),
    tri_size=(512, 512),
    runs=3,
)
QUICK = dict(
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
        row.update({k: _bench.stats([m.get(k, 0.0) for m in ms]) for k in PASSES})
        row.update(issued_taps(gbuffer(renderer, mesh, cams[size]), cams[size], s))
        rows.append(row)
        print(f"{size[0]}x{size[1]}: " + ", ".join(f"{k} {row[k]['median']:.1f}" for k in PASSES) + " ms (medians)")
    fits = {k: fit(rows, "pixels", k) for k in PASSES}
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
    for k in PASSES:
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="smoke run: tiny sizes, 1 round, output to a temporary folder")
    ap.add_argument("--runs", type=int, default=None, help="measured rounds per sweep (default 3; --quick 1)")
    ap.add_argument("--out", default=None, help="JSON path (default benchmarks/results/scaling.json)")
    ap.add_argument(
        "--plot", default=None, help="PNG path (default docs/img/scaling.png, or beside a non-default --out)"
    )
    args = ap.parse_args(argv)
    cfg = dict(QUICK if args.quick else FULL)
    if args.runs is not None:
        if args.runs < 1:
            ap.error(f"--runs must be at least 1, got {args.runs}")
        cfg["runs"] = args.runs
    out = _bench.out_path(args.out, args.quick, "scaling.json")
    committed = out.resolve() == (_bench.RESULTS / "scaling.json").resolve()
    png = (
        Path(args.plot)
        if args.plot
        else (_bench.ROOT / "docs" / "img" / "scaling.png" if committed else out.with_suffix(".png"))
    )
    renderer = Renderer()
    _bench.require_timestamps(renderer)
    doc = _bench.run_record("scaling.py", argv, renderer)
    mesh = renderer.upload(hb.demo_scene())
    results = {
        "pixels": sweep_pixels(renderer, mesh, cfg["pixels"], cfg["runs"]),
        "taps": sweep_taps(renderer, mesh, cfg["taps_size"], cfg["directions"], cfg["steps"], cfg["runs"]),
        "triangles": sweep_triangles(renderer, cfg["triangles"], cfg["tri_size"], cfg["runs"]),
    }
    plot(results, png)
    doc.update(runs=cfg["runs"], plot=str(png), results=results)
    _bench.write_json(out, doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
