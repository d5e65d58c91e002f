"""What accuracy costs in time: HBAO / GTAO settings against ray-traced truth.

    python benchmarks/accuracy_vs_time.py            # default, 512 x 512, ~6 min on lavapipe (2 cores)
    python benchmarks/accuracy_vs_time.py --quick    # 128 x 128, a few settings, ~10 s
    python benchmarks/accuracy_vs_time.py --replot benchmarks/results/accuracy_vs_time.json  # outputs only

For each scene (the demo scene, two closed-form scenes, a generated city of
boxes) and estimator ('hbao' scored against the ray-traced 'uniform' estimand
with W(t) = 1 - t^2/R^2, 'gtao' against 'cosine' with a hard radius R), every
setting of the sweep (directions x steps, blur kind and passes, radius,
resolution) is rendered once to warm up, then --reps times; the table keeps the
median per-pass GPU time (timestamp queries) and whole-call wall time, and the
error of the final AO against the truth over hit pixels: mean |e|, RMSE, p99.

Truth: trace_ao with --truth-samples (default 1024) hemisphere rays per pixel;
its mean per-pixel standard error is reported (``truth_stderr``; the i.i.d.
formula, which over-states the stratified sampler's real error about 4x).  The
ray tracer's own rows (``method = 'raytrace'``) trace 1 to 256 samples with other
seeds and are scored against the same truth (their error includes the truth's
noise).  Preset rows ("preset NAME") render Settings.preset(NAME); the presets
table gives, per preset, the ray tracer's time for the same mean |e| (log-log
interpolation between its sample counts).

Outputs: benchmarks/results/accuracy_vs_time.{json,csv,md} and
docs/img/pareto.png (error against time; Pareto fronts per estimator).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from hbao_wgpu import Settings
from hbao_wgpu.validation.raytrace import RayScene, trace_ao
from hbao_wgpu.validation.scenes import accuracy_scenes

ROOT = Path(__file__).resolve().parent.parent

ESTIMATORS = {"hbao": ("uniform", True), "gtao": ("cosine", False)}
RT_SAMPLES = (1, 2, 4, 16, 64, 256)


def sweep(quick: bool):
    """(label, dict of Settings overrides, resolution divisor)."""
    rows = []
    if quick:
        for d, s in ((4, 4), (8, 8), (16, 16)):
            rows.append((f"d{d} s{s} gauss2", dict(directions=d, steps=s), 1))
        rows.append(("d8 s8 none", dict(directions=8, steps=8, blur="none"), 1))
        rows.append(("d8 s8 half-res", dict(directions=8, steps=8), 2))
        return rows + preset_rows()[:1]
    for d, s in ((4, 2), (4, 4), (4, 8), (8, 4), (8, 8), (8, 16), (12, 6), (16, 8), (16, 16), (32, 16), (32, 32)):
        rows.append((f"d{d} s{s} gauss2", dict(directions=d, steps=s), 1))
    for kind, k in (
        ("none", 0),
        ("gaussian", 1),
        ("gaussian", 4),
        ("gaussian_wide", 4),
        ("bilateral", 2),
        ("bilateral", 4),
    ):
        tag = {"gaussian": "gauss", "gaussian_wide": "wide", "bilateral": "bilat", "none": "none"}[kind]
        rows.append((f"d8 s8 {tag}{k if k else ''}", dict(directions=8, steps=8, blur=kind, blur_passes=max(k, 1)), 1))
    for kind, k in (("none", 0), ("bilateral", 4)):
        tag = "none" if kind == "none" else "bilat4"
        rows.append((f"d16 s16 {tag}", dict(directions=16, steps=16, blur=kind, blur_passes=max(k, 1)), 1))
        rows.append((f"d4 s4 {tag}", dict(directions=4, steps=4, blur=kind, blur_passes=max(k, 1)), 1))
    # max_radius_px (default 64) clamps R on screen: at 512 x 512 it cuts R short
    # for most pixels of these scenes; 256 px lets the march reach R.
    for d, s in ((4, 4), (8, 4), (8, 8), (16, 8), (16, 16)):
        rows.append((f"d{d} s{s} gauss2 maxr256", dict(directions=d, steps=s, max_radius_px=256.0), 1))
    rows.append(
        ("d8 s8 bilat2 maxr256", dict(directions=8, steps=8, blur="bilateral", blur_passes=2, max_radius_px=256.0), 1)
    )
    rows.append(
        (
            "d16 s16 bilat2 maxr256",
            dict(directions=16, steps=16, blur="bilateral", blur_passes=2, max_radius_px=256.0),
            1,
        )
    )
    rows.append(("d8 s8 R/2", dict(directions=8, steps=8, radius_scale=0.5), 1))
    rows.append(("d8 s8 max_r 16px", dict(directions=8, steps=8, max_radius_px=16.0), 1))
    rows.append(("d8 s8 half-res", dict(directions=8, steps=8), 2))
    rows.append(("d16 s16 half-res", dict(directions=16, steps=16), 2))
    rows.append(("d8 s8 quarter-res", dict(directions=8, steps=8), 4))
    rows.append(("defaults (bias 30)", dict(bias_deg=30.0), 1))
    return rows + preset_rows()


def preset_rows():
    from hbao_wgpu.settings import PRESETS

    return [(f"preset {name}", dict(PRESETS[name]), 1) for name in PRESETS if name != "custom"]


def make_settings(R, est, over):
    estimand, att = ESTIMATORS[est]
    over = dict(over)
    scale = over.pop("radius_scale", 1.0)
    # bias 0: the meshes are exact, a bias only hides true occlusion (the
    # "defaults" row shows the default 30 degrees).
    kw = dict(radius=R * scale, bias_deg=0.0, estimator=est, attenuation=att)
    kw.update(over)
    return Settings(**kw)


def errors(ao, truth, hit):
    e = ao.astype(np.float64)[hit] - truth[hit]
    a = np.abs(e)
    return dict(
        mae=float(a.mean()), rmse=float(np.sqrt(np.mean(e * e))), p99=float(np.percentile(a, 99)), bias=float(e.mean())
    )


def upsample(a, f, shape):
    return np.repeat(np.repeat(a, f, 0), f, 1)[: shape[0], : shape[1]]


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="128 x 128, 6 settings, 256-sample truth (~10 s)")
    ap.add_argument("--size", type=int, default=None, help="image side (default 512; quick 128)")
    ap.add_argument("--reps", type=int, default=None, help="timed renders per setting (default 3; quick 1)")
    ap.add_argument(
        "--truth-samples", type=int, default=None, help="ray-traced truth samples (default 1024; quick 256)"
    )
    ap.add_argument("--scenes", default=None, help="comma-separated subset of demo,sphere_on_floor,corner,city")
    ap.add_argument(
        "--only", default=None, help="comma-separated substrings: run only the settings whose label has one"
    )
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results"), help="results folder")
    ap.add_argument("--plot", default=str(ROOT / "docs" / "img" / "pareto.png"), help="Pareto plot PNG")
    ap.add_argument(
        "--replot",
        default=None,
        metavar="JSON",
        help="rewrite the table, CSV and plot from an earlier run's JSON (no rendering)",
    )
    return ap.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    if args.replot:
        data = json.loads(Path(args.replot).read_text())
        m = data["meta"]
        args.quick = m["quick"]
        write_outputs(
            data["rows"], args, m["adapter"], m["machine"], m["size"], m["truth_samples"], m["reps"], m["elapsed_s"]
        )
        return 0
    size = args.size or (128 if args.quick else 512)
    reps = args.reps or (1 if args.quick else 3)
    n_truth = args.truth_samples or (256 if args.quick else 1024)
    rt_samples = (1, 4, 16) if args.quick else RT_SAMPLES

    from hbao_wgpu.gpu import Renderer

    r = Renderer()
    info = r.adapter_info
    adapter = (
        f"{info.get('device')} ({info.get('adapter_type')}, {info.get('backend_type')}; {info.get('description')})"
    )
    machine = f"{platform.machine()}, {os.cpu_count()} CPU cores, {platform.system()} {platform.release()}"
    print(f"adapter: {adapter}\nmachine: {machine}\ntimestamps: {r.has_timestamps}")

    all_scenes = accuracy_scenes(size)
    names = args.scenes.split(",") if args.scenes else list(all_scenes)
    plan = [row for row in sweep(args.quick) if not args.only or any(o in row[0] for o in args.only.split(","))]
    bar = tqdm(total=len(names) * len(ESTIMATORS) * (len(plan) + len(rt_samples) + 1), desc="accuracy vs time")
    rows = []
    t_start = time.perf_counter()
    for name in names:
        mesh, cam, R = all_scenes[name]
        rs = RayScene(mesh)
        for est, (estimand, att) in ESTIMATORS.items():
            truth = trace_ao(rs, cam, R, samples=n_truth, estimand=estimand, attenuation=att, seed=1)
            base = truth_row(name, est, R, size, n_truth, truth)
            bar.update(1)
            for n in rt_samples:
                rt = trace_ao(rs, cam, R, samples=n, estimand=estimand, attenuation=att, seed=100 + n)
                rows.append(raytrace_row(base, n, rt, truth))
                bar.update(1)
            for label, over, div in plan:
                rows.append(gpu_row(base, r, mesh, cam, label, make_settings(R, est, over), div, reps, truth))
                bar.update(1)
    bar.close()
    elapsed = time.perf_counter() - t_start
    write_outputs(rows, args, adapter, machine, size, n_truth, reps, elapsed)
    print(f"done in {elapsed:.0f} s")
    return 0


def truth_row(name, est, R, size, n_truth, truth) -> dict:
    """The columns every row of one (scene, estimator) shares: the setting and its truth."""
    estimand, att = ESTIMATORS[est]
    hit = truth["hit"]
    return dict(
        scene=name,
        estimator=est,
        estimand=estimand,
        attenuation=att,
        radius=R,
        size=size,
        truth_samples=n_truth,
        truth_stderr=float(truth["stderr"][hit].mean()),
        truth_time_s=truth["time_s"],
        hit_pixels=int(hit.sum()),
    )


def raytrace_row(base, n, rt, truth) -> dict:
    """A ray tracer's row: n samples a pixel, wall time, error against the truth."""
    return dict(
        base,
        method="raytrace",
        setting=f"raytrace {n} spp",
        directions=None,
        steps=None,
        blur=None,
        blur_passes=None,
        res_div=1,
        gbuffer_ms=None,
        hbao_ms=None,
        blur_ms=None,
        gpu_ms=None,
        wall_ms=rt["time_s"] * 1e3,
        samples=n,
        **errors(rt["ao"], truth["ao"], truth["hit"]),
    )


def gpu_row(base, r, mesh, cam, label, s, div, reps, truth) -> dict:
    """A GPU setting's row: one warm-up render, then the medians of `reps` timed ones;
    the error of the last render (upsampled when rendered at 1/div resolution)."""
    c = cam if div == 1 else cam.with_size(cam.width // div, cam.height // div)
    r.render(mesh, c, s)  # warm-up: pipeline compilation
    times, walls, res = [], [], None
    for _ in range(reps):
        res = r.render(mesh, c, s)
        times.append(res.times_ms or {})
        walls.append(res.wall_ms)
    med = {k: float(np.median([t.get(k, np.nan) for t in times])) for k in ("gbuffer", "hbao", "blur")}
    ao = res.ao if div == 1 else upsample(res.ao, div, truth["ao"].shape)
    return dict(
        base,
        method="gpu",
        setting=label,
        directions=s.directions,
        steps=s.steps,
        blur=s.blur,
        blur_passes=s.blur_passes,
        res_div=div,
        gbuffer_ms=med["gbuffer"],
        hbao_ms=med["hbao"],
        blur_ms=med["blur"],
        gpu_ms=med["gbuffer"] + med["hbao"] + med["blur"],
        wall_ms=float(np.median(walls)),
        samples=None,
        bias_deg=s.bias_deg,
        radius_used=s.radius,
        max_radius_px=s.max_radius_px,
        **errors(ao, truth["ao"], truth["hit"]),
    )


def pareto(points):
    """Indices of the points not dominated in (time, error), both minimised."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    best, out = math.inf, []
    for i in order:
        if points[i][1] < best:
            out.append(i)
            best = points[i][1]
    return out


def summary(rows):
    """Per (estimator, setting): mean over scenes of time and error."""
    keys = {}
    for row in rows:
        keys.setdefault((row["estimator"], row["method"], row["setting"]), []).append(row)
    out = []
    for (est, method, setting), rs in keys.items():
        t = float(np.mean([x["gpu_ms"] if x["method"] == "gpu" else x["wall_ms"] for x in rs]))
        out.append(
            dict(
                estimator=est,
                method=method,
                setting=setting,
                scenes=len(rs),
                time_ms=t,
                res_div=rs[0]["res_div"],
                wall_ms=float(np.mean([x["wall_ms"] for x in rs])),
                hbao_ms=float(np.mean([x["hbao_ms"] for x in rs])) if method == "gpu" else None,
                blur_ms=float(np.mean([x["blur_ms"] for x in rs])) if method == "gpu" else None,
                mae=float(np.mean([x["mae"] for x in rs])),
                rmse=float(np.mean([x["rmse"] for x in rs])),
                p99=float(np.mean([x["p99"] for x in rs])),
            )
        )
    return out


def raytrace_time_for(summ, est, mae):
    """Ray-tracer time (ms) reaching mean |e| = mae for estimator est's
    estimand: log-log interpolation between its sample counts; beyond them,
    error ~ 1/sqrt(samples) (time ~ samples)."""
    rt = sorted((s["time_ms"], s["mae"]) for s in summ if s["estimator"] == est and s["method"] == "raytrace")
    if not rt or not mae > 0:
        return None
    if mae >= rt[0][1]:
        return rt[0][0] * (rt[0][1] / mae) ** 2
    if mae <= rt[-1][1]:
        return rt[-1][0] * (rt[-1][1] / mae) ** 2
    for (t0, e0), (t1, e1) in zip(rt[:-1], rt[1:], strict=False):
        if e1 <= mae <= e0:
            f = math.log(mae / e0) / math.log(e1 / e0)
            return math.exp(math.log(t0) + f * math.log(t1 / t0))
    return None


def preset_table(summ):
    """Rows (preset, estimator, time, wall, mae, rmse, p99, ray-tracer ms for that mae)."""
    out = []
    for s in summ:
        if s["method"] == "gpu" and s["setting"].startswith("preset "):
            out.append(
                dict(
                    preset=s["setting"].split()[1],
                    estimator=s["estimator"],
                    time_ms=s["time_ms"],
                    wall_ms=s["wall_ms"],
                    mae=s["mae"],
                    rmse=s["rmse"],
                    p99=s["p99"],
                    raytrace_ms_same_error=raytrace_time_for(summ, s["estimator"], s["mae"]),
                )
            )
    return out


def write_outputs(rows, args, adapter, machine, size, n_truth, reps, elapsed):
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summ = summary(rows)
    mark_pareto(summ)
    meta = dict(
        adapter=adapter,
        machine=machine,
        size=size,
        truth_samples=n_truth,
        reps=reps,
        quick=bool(args.quick),
        elapsed_s=elapsed,
        python=sys.version.split()[0],
        time_note="GPU time = gbuffer + hbao + blur timestamp medians; raytrace rows: wall time",
    )
    presets = preset_table(summ)
    (out / "accuracy_vs_time.json").write_text(
        json.dumps(dict(meta=meta, rows=rows, summary=summ, presets=presets), indent=1)
    )
    cols = list(dict.fromkeys(k for row in rows for k in row))
    with open(out / "accuracy_vs_time.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        for row in rows:
            w.writerow(row)
    lines = markdown_intro(rows, adapter, machine, size, n_truth)
    for est in ESTIMATORS:
        lines += estimator_table(summ, est)
    if presets:
        lines += preset_tables(rows, presets)
    (out / "accuracy_vs_time.md").write_text("\n".join(lines))
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib missing (pip install hbao-wgpu[bench]): no plot")
        return
    fig, axes = plt.subplots(1, 2, figsize=(12, 5), sharey=False)
    for ax, est in zip(axes, ESTIMATORS, strict=False):
        plot_panel(ax, [s for s in summ if s["estimator"] == est], est, size)
    fig.suptitle(f"{adapter}", fontsize=8)
    fig.tight_layout()
    Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.plot, dpi=110)
    print(f"wrote {out}/accuracy_vs_time.{{json,csv,md}} and {args.plot}")


def mark_pareto(summ):
    """Set each summary row's ``pareto`` (on its estimator's front over all rows) and
    ``pareto_settings`` (on the front of the full-resolution GPU settings alone)."""
    for est in ESTIMATORS:
        sel = [s for s in summ if s["estimator"] == est]
        front = pareto([(s["time_ms"], s["mae"]) for s in sel])
        # Presets can only pick Settings, not a lower resolution or the ray
        # tracer: the front of the full-resolution GPU settings alone.
        full = [i for i, s in enumerate(sel) if s["method"] == "gpu" and s["res_div"] == 1]
        front_full = [full[j] for j in pareto([(sel[i]["time_ms"], sel[i]["mae"]) for i in full])]
        for i, s in enumerate(sel):
            s["pareto"] = i in front
            s["pareto_settings"] = i in front_full


def markdown_intro(rows, adapter, machine, size, n_truth) -> list[str]:
    return [
        f"Accuracy against time, {size} x {size}, mean over scenes ({', '.join(sorted({r['scene'] for r in rows}))}).",
        f"Adapter: {adapter}; machine: {machine}.",
        f"Truth: ray tracing, {n_truth} samples/pixel; mean per-pixel stderr of the truth: "
        + ", ".join(
            f"{est} {np.mean([r['truth_stderr'] for r in rows if r['estimator'] == est]):.4f}" for est in ESTIMATORS
        )
        + ".",
        "Time: GPU timestamps (G-buffer + AO + blur, median of the timed renders) for HBAO/GTAO rows, wall time "
        "for ray-tracing rows.  Error: final AO minus truth over hit pixels.  * = on the Pareto front "
        "(time, mean |e|) of its estimator; + = on the front of the full-resolution GPU settings alone "
        "(what a Settings preset can pick).",
        "",
    ]


def estimator_table(summ, est) -> list[str]:
    """The markdown table of one estimator's settings, fastest first."""
    estimand, att = ESTIMATORS[est]
    lines = [
        f"**{est}** (against the {estimand} estimand, {'W(t)' if att else 'hard radius'})",
        "",
        "| setting | time ms | AO pass ms | blur ms | wall ms | mean abs | RMSE | p99 | |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    sel = sorted((s for s in summ if s["estimator"] == est), key=lambda s: s["time_ms"])
    for s in sel:
        f = lambda v: "" if v is None else f"{v:.1f}"
        lines.append(
            f"| {s['setting']} | {s['time_ms']:.1f} | {f(s['hbao_ms'])} | {f(s['blur_ms'])} | "
            f"{s['wall_ms']:.1f} | {s['mae']:.4f} | {s['rmse']:.4f} | {s['p99']:.3f} | "
            f"{'*' if s['pareto'] else ''}{'+' if s['pareto_settings'] else ''} |"
        )
    return lines + [""]


def preset_tables(rows, presets) -> list[str]:
    """The markdown tables of the presets: mean over the scenes, then per scene."""
    lines = [
        "**Presets** (Settings.preset(name); mean over the scenes; ray tracer: time its Monte Carlo "
        "estimate needs for the same mean |e| against the same truth)",
        "",
        "| preset | estimator (estimand) | time ms | wall ms | mean abs | RMSE | p99 | ray tracer ms, same error |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for p in presets:
        rt = "" if p["raytrace_ms_same_error"] is None else f"{p['raytrace_ms_same_error']:.1f}"
        lines.append(
            f"| {p['preset']} | {p['estimator']} ({ESTIMATORS[p['estimator']][0]}) | {p['time_ms']:.1f} | "
            f"{p['wall_ms']:.1f} | {p['mae']:.4f} | {p['rmse']:.4f} | {p['p99']:.3f} | {rt} |"
        )
    scenes = sorted({r["scene"] for r in rows})
    lines += [
        "",
        "Presets per scene (mean abs error; GPU ms):",
        "",
        "| preset | estimator | " + " | ".join(scenes) + " |",
        "| --- | --- |" + " ---: |" * len(scenes),
    ]
    for p in presets:
        cells = []
        for sc in scenes:
            m = [
                r
                for r in rows
                if r["scene"] == sc and r["estimator"] == p["estimator"] and r["setting"] == f"preset {p['preset']}"
            ]
            cells.append(f"{m[0]['mae']:.4f} ({m[0]['gpu_ms']:.0f} ms)" if m else "")
        lines.append(f"| {p['preset']} | {p['estimator']} | " + " | ".join(cells) + " |")
    return lines + [""]


def plot_panel(ax, sel, est, size):
    """One estimator's error-against-time scatter: settings, ray tracer, fronts, presets."""
    for method, mk, col in (("gpu", "o", "tab:blue"), ("raytrace", "s", "tab:red")):
        pts = [s for s in sel if s["method"] == method]
        label = "HBAO/GTAO settings" if method == "gpu" else "ray tracer (spp)"
        ax.scatter([s["time_ms"] for s in pts], [s["mae"] for s in pts], marker=mk, c=col, label=label, alpha=0.8)
    front = sorted((s for s in sel if s["pareto"]), key=lambda s: s["time_ms"])
    ax.plot([s["time_ms"] for s in front], [s["mae"] for s in front], "k--", lw=1, label="Pareto front")
    ff = sorted((s for s in sel if s["pareto_settings"]), key=lambda s: s["time_ms"])
    ax.plot(
        [s["time_ms"] for s in ff],
        [s["mae"] for s in ff],
        ":",
        c="tab:gray",
        lw=1,
        label="front of full-resolution settings",
    )
    for s in front:
        if not s["setting"].startswith("preset"):
            ax.annotate(s["setting"], (s["time_ms"], s["mae"]), fontsize=7, xytext=(3, 3), textcoords="offset points")
    pre = [s for s in sel if s["setting"].startswith("preset")]
    ax.scatter(
        [s["time_ms"] for s in pre],
        [s["mae"] for s in pre],
        marker="*",
        s=140,
        c="tab:green",
        edgecolors="k",
        zorder=5,
        label="presets",
    )
    for s in pre:
        name = s["setting"].split()[1]
        pos = (s["time_ms"], s["mae"])
        ax.annotate(name, pos, fontsize=8, color="darkgreen", xytext=(4, -10), textcoords="offset points")
    for s in (s for s in sel if s["method"] == "raytrace" and not s["pareto"]):
        spp = s["setting"].replace("raytrace ", "")
        ax.annotate(
            spp, (s["time_ms"], s["mae"]), fontsize=7, color="tab:red", xytext=(4, 2), textcoords="offset points"
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("time per frame, ms (GPU timestamps; ray tracer: wall)")
    ax.set_ylabel("mean |AO - truth| over hit pixels")
    ax.set_title(f"{est} vs {ESTIMATORS[est][0]} truth, {size}x{size}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)


if __name__ == "__main__":
    sys.exit(main())
