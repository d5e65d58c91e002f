"""What accuracy costs in time: HBAO / GTAO settings against ray-traced truth.

    python benchmarks/accuracy_vs_time.py            # default, 512 x 512, ~7 min on lavapipe (2 cores)
    python benchmarks/accuracy_vs_time.py --quick    # 128 x 128, a few settings, ~15 s, to a temp folder
    python benchmarks/accuracy_vs_time.py --replot benchmarks/results/accuracy_vs_time.json  # outputs only

For each scene (the demo scene, two closed-form scenes, a generated city of
boxes) and estimator ('hbao' scored against the ray-traced 'uniform' estimand
with W(t) = 1 - t^2/R^2, 'gtao' against 'cosine' with a hard radius R), every
setting of the sweep (directions x steps, blur kind and passes, radius,
max_radius_px, Settings.resolution) is rendered once to warm up, then --reps
times, through the normal renderer; the table keeps the median GPU time of each
pass (timestamp queries) and the whole call's wall time, and the error of the
final (full-resolution) AO against the truth over hit pixels: mean |e|, RMSE, p99.
"AO pass" time = every pass between the G-buffer render passes and the blur
(those that turn the G-buffer into AO at full resolution: linearize, downsample,
HBAO, upsample, and any later one), GPU time = every pass, G-buffer included;
"layer 2" time = the peel and the passes on the second layer.  Variant rows
("preset NAME +L2", "+Lauto", "+gb0.25") render each preset with a second depth
layer, the automatic layer choice or a guard band; the Variants table gives
their error and time ratios per scene.

Truth: trace_ao with --truth-samples (default 1024) hemisphere rays per pixel;
its mean per-pixel standard error is reported (``truth_stderr``; the i.i.d.
formula, which over-states the stratified sampler's real error about 4x).  The
ray tracer's own rows (``method = 'raytrace'``) trace 1 to 256 samples with other
seeds and are scored against the same truth (their error includes the truth's
noise).  Preset rows ("preset NAME") render Settings.preset(NAME), and "preset
NAME @RES" the same at another resolution; the presets table gives, per preset,
the ray tracer's time for the same mean |e| (log-log interpolation between its
sample counts).

Outputs: only the full default run (no --quick, --only, --scenes; default
--size, --reps, --truth-samples) writes the committed results,
benchmarks/results/accuracy_vs_time.{json,csv,md} and docs/img/pareto.png (error
against time; Pareto fronts per estimator).  Any other run writes them into
--out-dir, or without it into a new temporary folder, which it prints.  Every
file records the command line, the adapter and the load average.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import platform
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

_REPO = Path(__file__).resolve().parent.parent
if (_REPO / "hbao_wgpu").is_dir() and str(_REPO) not in sys.path:
    sys.path.insert(0, str(_REPO))  # a source checkout: measure the checkout's package, not an installed copy

from hbao_wgpu import Settings  # noqa: E402
from hbao_wgpu.settings import PRESETS, RESOLUTIONS  # noqa: E402
from hbao_wgpu.validation.raytrace import RayScene, trace_ao  # noqa: E402
from hbao_wgpu.validation.scenes import accuracy_scenes  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
RESULTS_DIR = ROOT / "benchmarks" / "results"
PLOT = ROOT / "docs" / "img" / "pareto.png"
NAMES = ("accuracy_vs_time.json", "accuracy_vs_time.csv", "accuracy_vs_time.md")
SCHEMA = 3  # v3: per-pass times as a dict, layer-2 time apart, variant rows (v2: fixed pass columns)

ESTIMATORS = {"hbao": ("uniform", True), "gtao": ("cosine", False)}
RT_SAMPLES = (1, 2, 4, 16, 64, 256)
FULL_RUN = dict(size=512, reps=3, truth_samples=1024)
QUICK_RUN = dict(size=128, reps=1, truth_samples=256)
TAG = {"gaussian": "gauss", "gaussian_wide": "wide", "bilateral": "bilat", "none": "none"}
# How the passes' times are grouped, by pass name (AOResult.times_ms keys): the G-buffer
# render passes, the blur, and the "AO pass" = every other pass (G-buffer in,
# full-resolution AO out), so a pass added later is counted without naming it here.
# The layer-2 share (the peel and every pass working on layer 2) is also given apart.
GBUFFER_PASSES = ("gbuffer", "gbuffer_peel")
BLUR_PASSES = ("blur",)
TIME_COLUMNS = ("gbuffer_ms", "ao_ms", "blur_ms", "layer2_ms", "gpu_ms")
#: Variants scored on every preset at its own resolution: (label suffix, Settings
#: overrides).  A variant whose setting this version of Settings lacks is skipped.
VARIANTS = (
    ("L1", dict(layers=1)),
    ("L2", dict(layers=2)),
    ("Lauto", dict(layers="auto")),
    ("gb0.25", dict(guard_band=0.25)),
    ("mips", dict(depth_mips=True)),
)


def label(d, s, blur="gaussian", k=2, maxr=None, resolution="full") -> str:
    """'d8 s8 bilat2 maxr256 half': directions, steps, blur kind and passes, clamp, resolution."""
    parts = [f"d{d} s{s}", f"{TAG[blur]}{k if blur != 'none' else ''}"]
    if maxr is not None:
        parts.append(f"maxr{maxr:g}")
    if resolution != "full":
        parts.append(resolution)
    return " ".join(parts)


def setting(d, s, blur="gaussian", k=2, maxr=None, resolution="full"):
    """(label, Settings overrides) of one sweep row."""
    over = dict(directions=d, steps=s, blur=blur, blur_passes=max(k, 1), resolution=resolution)
    if maxr is not None:
        over["max_radius_px"] = float(maxr)
    return label(d, s, blur, k, maxr, resolution), over


def sweep(quick: bool, size: int) -> list[tuple[str, dict]]:
    """(label, Settings overrides): the settings scored at size x size, presets at every
    resolution last."""
    if quick:
        rows = [setting(d, s) for d, s in ((4, 4), (8, 8), (16, 16))]
        rows += [setting(8, 8, "none", 0)]
        rows += [setting(8, 8, "bilateral", 2, 256, res) for res in ("half", "quarter")]
        return rows + preset_rows(list(PRESETS)[:1], size)
    rows = [setting(d, s) for d, s in ((4, 2), (4, 4), (4, 8), (8, 4), (8, 8), (8, 16), (12, 6), (16, 8), (16, 16))]
    rows += [setting(d, s) for d, s in ((32, 16), (32, 32))]
    for kind, k in (("none", 0), ("gaussian", 1), ("gaussian", 4), ("gaussian_wide", 4), ("bilateral", 2)):
        rows.append(setting(8, 8, kind, k))
    rows += [setting(8, 8, "bilateral", 4)]
    for kind, k in (("none", 0), ("bilateral", 4)):
        rows += [setting(16, 16, kind, k), setting(4, 4, kind, k)]
    rows.append(("d8 s8 R/2", dict(directions=8, steps=8, radius_scale=0.5)))
    rows.append(("d8 s8 max_r 16px", dict(directions=8, steps=8, max_radius_px=16.0)))
    rows.append(("defaults (bias 30)", dict(bias_deg=30.0)))
    return rows + resolution_grid() + preset_rows(list(PRESETS), size)


def resolution_grid() -> list[tuple[str, dict]]:
    """max_radius_px 256 (at 64 px the clamp cuts R short for most pixels of these
    scenes at 512 x 512, as the presets know) with Gaussian and bilateral blurs at
    every resolution; d32 s32 only at half and quarter (full: preset rows)."""
    rows = []
    for res in RESOLUTIONS:
        sizes = ((4, 4), (8, 4), (8, 8), (16, 8), (16, 16)) + (((32, 32),) if res != "full" else ())
        for d, s in sizes:
            rows += [setting(d, s, "gaussian", 2, 256, res), setting(d, s, "bilateral", 2, 256, res)]
        rows += [setting(d, s, "none", 0, 256, res) for d, s in ((8, 8), (16, 16))]
    return rows


def preset_rows(names, size: int) -> list[tuple[str, dict]]:
    """'preset NAME' at the preset's own resolution (resolution 'auto' as it resolves at
    size x size), 'preset NAME @RES' at each other one, and 'preset NAME +VARIANT'
    (VARIANTS) at its own resolution."""
    rows = []
    for name in (n for n in names if n != "custom"):
        own = Settings(**PRESETS[name]).for_size(size, size).resolution
        rows.append((f"preset {name}", dict(PRESETS[name])))
        rows += [(f"preset {name} @{res}", {**PRESETS[name], "resolution": res}) for res in RESOLUTIONS if res != own]
        rows += [
            (f"preset {name} +{tag}", {**PRESETS[name], **over})
            for tag, over in available_variants()
            if any(PRESETS[name].get(k, getattr(Settings(), k)) != v for k, v in over.items())  # not the preset itself
        ]
    return rows


def available_variants() -> list[tuple[str, dict]]:
    """The VARIANTS this version of Settings can render (their fields exist and accept the value)."""
    out = []
    for tag, over in VARIANTS:
        try:
            Settings(**over)
        except (TypeError, ValueError):
            continue
        out.append((tag, over))
    return out


def family(lbl: str) -> str:
    """The label without its resolution: rows of one family differ in resolution only
    (a variant row, '+TAG', is a family of its own)."""
    words = lbl.split()
    if words and (words[-1] in RESOLUTIONS or words[-1].lstrip("@") in RESOLUTIONS):
        words = words[:-1]
    return " ".join(words)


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


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="128 x 128, a few settings, 256-sample truth (~15 s)")
    ap.add_argument("--size", type=int, default=None, help="image side (default 512; quick 128)")
    ap.add_argument("--reps", type=int, default=None, help="timed renders per setting (default 3; quick 1)")
    ap.add_argument(
        "--truth-samples", type=int, default=None, help="ray-traced truth samples (default 1024; quick 256)"
    )
    ap.add_argument("--scenes", default=None, help="comma-separated subset of demo,sphere_on_floor,corner,city")
    ap.add_argument(
        "--only", default=None, help="comma-separated substrings: run only the settings whose label has one"
    )
    ap.add_argument(
        "--out-dir",
        default=None,
        help="write the JSON, CSV, table and pareto.png here (default: the committed results for the full "
        "default run, a new temporary folder for any other)",
    )
    ap.add_argument(
        "--replot",
        default=None,
        metavar="JSON",
        help="rewrite the table, CSV and plot from an earlier run's JSON (no rendering)",
    )
    return ap.parse_args(argv)


def run_plan(args) -> dict:
    """size, reps, truth_samples of this run, and whether it is the full default run
    (the only one allowed to write the committed results)."""
    base = QUICK_RUN if args.quick else FULL_RUN
    plan = dict(
        size=args.size or base["size"],
        reps=args.reps or base["reps"],
        truth_samples=args.truth_samples or base["truth_samples"],
    )
    subset = args.quick or args.only or args.scenes
    plan["full_run"] = not subset and all(plan[k] == FULL_RUN[k] for k in FULL_RUN)
    return plan


def destinations(out_dir, full_run: bool) -> tuple[Path, Path]:
    """(results folder, plot path): --out-dir if given; else the committed files for
    the full default run only, a new temporary folder for any other run
    (tests/accuracy/test_accuracy.py::test_benchmark_quick_smoke checks a --quick run
    leaves the committed files as they are)."""
    if out_dir:
        d = Path(out_dir)
        return d, d / "pareto.png"
    if full_run:
        return RESULTS_DIR, PLOT
    d = Path(tempfile.mkdtemp(prefix="accuracy_vs_time_"))
    return d, d / "pareto.png"


def command_line(argv) -> str:
    """The exact command that made the results: the interpreter's own argv when run as
    a script, else the script and the argv main() was given."""
    if argv is None:
        return shlex.join(getattr(sys, "orig_argv", [sys.executable, *sys.argv]))
    return shlex.join([sys.executable, str(Path(__file__).resolve()), *argv])


def git_revision() -> str | None:
    """The checkout's commit, '+dirty' when tracked files differ from it (None outside git)."""
    try:
        run = lambda *a: subprocess.run(["git", *a], cwd=ROOT, capture_output=True, text=True, timeout=10)
        head = run("rev-parse", "--short", "HEAD")
        if head.returncode:
            return None
        dirty = run("status", "--porcelain", "--untracked-files=no").stdout.strip()
        return head.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


def main(argv=None):
    args = parse_args(argv)
    if args.replot:
        return replot(args, command_line(argv))
    plan = run_plan(args)
    from hbao_wgpu.gpu import Renderer

    r = Renderer()
    info = r.adapter_info
    adapter = (
        f"{info.get('device')} ({info.get('adapter_type')}, {info.get('backend_type')}; {info.get('description')})"
    )
    machine = f"{platform.machine()}, {os.cpu_count()} CPU cores, {platform.system()} {platform.release()}"
    print(f"adapter: {adapter}\nmachine: {machine}\ntimestamps: {r.has_timestamps}")
    meta = dict(
        schema=SCHEMA,
        command=command_line(argv),
        git=git_revision(),
        adapter=adapter,
        machine=machine,
        timestamps=bool(r.has_timestamps),
        quick=bool(args.quick),
        full_run=plan["full_run"],
        size=plan["size"],
        truth_samples=plan["truth_samples"],
        reps=plan["reps"],
        loadavg_start=list(os.getloadavg()),
        python=sys.version.split()[0],
        time_note="GPU time = every pass's timestamp median summed; AO pass = every pass but the G-buffer ones "
        "(gbuffer, gbuffer_peel) and the blur; raytrace rows: wall time",
    )
    t_start = time.perf_counter()
    rows = measure(r, args, plan)
    meta["elapsed_s"] = time.perf_counter() - t_start
    meta["loadavg_end"] = list(os.getloadavg())
    out, plot = destinations(args.out_dir, plan["full_run"])
    write_outputs(rows, meta, out, plot)
    print(f"done in {meta['elapsed_s']:.0f} s")
    return 0


def replot(args, command: str) -> int:
    """Rewrite the outputs from an earlier run's JSON (its meta kept, the replot's command added)."""
    data = json.loads(Path(args.replot).read_text())
    meta = data.get("meta", {})
    if meta.get("schema") != SCHEMA:
        raise ValueError(
            f"{args.replot} was written by another version of this benchmark (schema {meta.get('schema')!r}, "
            f"this one reads {SCHEMA}): run the benchmark again"
        )
    meta["replot_command"] = command
    out, plot = destinations(args.out_dir, bool(meta.get("full_run")))
    write_outputs(data["rows"], meta, out, plot)
    return 0


def measure(r, args, plan) -> list[dict]:
    """Every row: per scene and estimator the ray tracer's, then the sweep's."""
    rt_samples = (1, 4, 16) if args.quick else RT_SAMPLES
    all_scenes = accuracy_scenes(plan["size"])
    names = args.scenes.split(",") if args.scenes else list(all_scenes)
    unknown = sorted(set(names) - set(all_scenes))
    if unknown:
        raise ValueError(f"--scenes: unknown scene(s) {unknown}; the scenes are {list(all_scenes)}")
    todo = [
        row
        for row in sweep(args.quick, plan["size"])
        if not args.only or any(o in row[0] for o in args.only.split(","))
    ]
    if not todo:
        raise ValueError(f"--only {args.only!r} matches no setting of the sweep")
    bar = tqdm(total=len(names) * len(ESTIMATORS) * (len(todo) + len(rt_samples) + 1), desc="accuracy vs time")
    rows = []
    for name in names:
        mesh, cam, R = all_scenes[name]
        rs = RayScene(mesh)
        for est, (estimand, att) in ESTIMATORS.items():
            n_truth = plan["truth_samples"]
            truth = trace_ao(rs, cam, R, samples=n_truth, estimand=estimand, attenuation=att, seed=1)
            base = truth_row(name, est, R, plan["size"], n_truth, truth)
            bar.update(1)
            for n in rt_samples:
                rt = trace_ao(rs, cam, R, samples=n, estimand=estimand, attenuation=att, seed=100 + n)
                rows.append(raytrace_row(base, n, rt, truth))
                bar.update(1)
            for lbl, over in todo:
                rows.append(gpu_row(base, r, mesh, cam, lbl, over, plan["reps"], truth))
                bar.update(1)
    bar.close()
    return rows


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
        family=f"raytrace {n} spp",
        overrides=None,
        resolution=None,
        directions=None,
        steps=None,
        blur=None,
        blur_passes=None,
        pass_ms=None,
        **dict.fromkeys(TIME_COLUMNS),
        wall_ms=rt["time_s"] * 1e3,
        samples=n,
        **errors(rt["ao"], truth["ao"], truth["hit"]),
    )


def is_layer2_pass(name: str) -> bool:
    """The peel, the automatic choice's probe and the passes that work on layer 2 only ('..._2')."""
    return name in ("gbuffer_peel", "layer_probe") or name.endswith("_2")


def pass_medians(times: list[dict]) -> dict:
    """Per pass, the median over the timed renders (ms) in ``pass_ms``, and the group
    sums of TIME_COLUMNS (NaN for all when the adapter has no timestamps)."""
    if not times or any(not t for t in times):
        return dict(pass_ms=None, **dict.fromkeys(TIME_COLUMNS, float("nan")))
    names = dict.fromkeys(k for t in times for k in t)
    med = {k: float(np.median([t.get(k, 0.0) for t in times])) for k in names}
    group = lambda pick: float(sum(v for k, v in med.items() if pick(k)))
    return dict(
        pass_ms=med,
        gbuffer_ms=group(lambda k: k in GBUFFER_PASSES),
        ao_ms=group(lambda k: k not in GBUFFER_PASSES and k not in BLUR_PASSES),
        blur_ms=group(lambda k: k in BLUR_PASSES),
        layer2_ms=group(is_layer2_pass),
        gpu_ms=group(lambda k: True),
    )


def gpu_row(base, r, mesh, cam, lbl, over, reps, truth) -> dict:
    """A GPU setting's row: one warm-up render, then the medians of `reps` timed ones;
    the error of the last render's final AO (full resolution at every Settings.resolution)."""
    s = make_settings(base["radius"], base["estimator"], over)
    r.render(mesh, cam, s)  # warm-up: pipeline compilation
    times, walls, res = [], [], None
    for _ in range(reps):
        res = r.render(mesh, cam, s)
        times.append(res.times_ms or {})
        walls.append(res.wall_ms)
    return dict(
        base,
        method="gpu",
        setting=lbl,
        family=family(lbl),
        overrides=dict(over),
        resolution=res.resolution,  # the one that ran: a preset's 'auto' resolved at this size
        directions=s.directions,
        steps=s.steps,
        blur=s.blur,
        blur_passes=s.blur_passes,
        layers=s.layers,
        layers_used=getattr(res, "layers", s.layers),  # what layers='auto' chose (AOResult.layers)
        **pass_medians(times),
        wall_ms=float(np.median(walls)),
        samples=None,
        bias_deg=s.bias_deg,
        radius_used=s.radius,
        max_radius_px=s.max_radius_px,
        **errors(res.ao, truth["ao"], truth["hit"]),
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
    """Per (estimator, setting): mean over scenes of the times and errors."""
    keys = {}
    for row in rows:
        keys.setdefault((row["estimator"], row["method"], row["setting"]), []).append(row)
    mean = lambda rs, k: float(np.mean([x[k] for x in rs])) if rs[0][k] is not None else None
    out = []
    for (est, method, lbl), rs in keys.items():
        out.append(
            dict(
                estimator=est,
                method=method,
                setting=lbl,
                family=rs[0]["family"],
                resolution=rs[0]["resolution"],
                overrides=rs[0]["overrides"],
                scenes=len(rs),
                time_ms=mean(rs, "gpu_ms" if method == "gpu" else "wall_ms"),
                **{k: mean(rs, k) for k in ("wall_ms", *TIME_COLUMNS[:-1], "mae", "rmse", "p99")},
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
    """Rows (preset, resolution, whether it is the preset's own, estimator, times, errors,
    ray-tracer ms for that mae), in PRESETS order, own resolution first."""
    out = []
    for s in summ:
        if s["method"] == "gpu" and s["setting"].startswith("preset ") and "+" not in s["setting"]:
            out.append(
                dict(
                    preset=s["setting"].split()[1],
                    resolution=s["resolution"],
                    own="@" not in s["setting"],
                    estimator=s["estimator"],
                    **{k: s[k] for k in ("time_ms", "ao_ms", "blur_ms", "wall_ms", "mae", "rmse", "p99")},
                    raytrace_ms_same_error=raytrace_time_for(summ, s["estimator"], s["mae"]),
                )
            )
    order = {n: i for i, n in enumerate(PRESETS)}
    return sorted(out, key=lambda p: (list(ESTIMATORS).index(p["estimator"]), order.get(p["preset"], 99), not p["own"]))


def mark_pareto(summ):
    """Set each summary row's ``pareto`` (on its estimator's front over all rows, the
    ray tracer's included) and ``pareto_settings`` (on the front of the GPU settings
    alone, every resolution: what a Settings preset can pick)."""
    for est in ESTIMATORS:
        sel = [s for s in summ if s["estimator"] == est]
        front = pareto([(s["time_ms"], s["mae"]) for s in sel])
        gpu = [i for i, s in enumerate(sel) if s["method"] == "gpu"]
        front_gpu = [gpu[j] for j in pareto([(sel[i]["time_ms"], sel[i]["mae"]) for i in gpu])]
        for i, s in enumerate(sel):
            s["pareto"] = i in front
            s["pareto_settings"] = i in front_gpu


def write_outputs(rows, meta, out: Path, plot: Path):
    """The JSON, CSV, markdown table and plot, each written whole (a temporary file
    renamed over the old one), the plot last."""
    summ = summary(rows)
    mark_pareto(summ)
    presets = preset_table(summ)
    texts = {
        "accuracy_vs_time.json": json.dumps(
            dict(meta=meta, rows=rows, summary=summ, presets=presets, variants=variant_summary(rows)), indent=1
        ),
        "accuracy_vs_time.csv": csv_text(rows, meta),
        "accuracy_vs_time.md": markdown(rows, summ, presets, meta),
    }
    png = plot_png(summ, meta)
    out.mkdir(parents=True, exist_ok=True)
    for name, text in texts.items():
        atomic_write(out / name, text.encode())
    if png is not None:
        plot.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(plot, png)
    print(f"wrote {out}/accuracy_vs_time.{{json,csv,md}}" + (f" and {plot}" if png is not None else ""))


def atomic_write(path: Path, data: bytes) -> None:
    """`data` into `path` whole or not at all, with the mode the file had (new: 0644)."""
    mode = path.stat().st_mode & 0o777 if path.exists() else 0o644
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def csv_text(rows, meta) -> str:
    """One line per row; every line carries the command and adapter that made it."""
    cols = ["command", "adapter", *dict.fromkeys(k for row in rows for k in row)]
    f = io.StringIO()
    w = csv.DictWriter(f, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for row in rows:
        cells = {k: json.dumps(v) if isinstance(v, dict) else v for k, v in row.items()}
        w.writerow(dict(cells, command=meta["command"], adapter=meta["adapter"]))
    return f.getvalue()


def markdown(rows, summ, presets, meta) -> str:
    lines = markdown_intro(rows, meta)
    for est in ESTIMATORS:
        lines += estimator_table(summ, est)
    lines += resolution_table(summ)
    if presets:
        lines += preset_tables(rows, presets)
    lines += variant_tables(rows)
    lines += layer_tables(rows)
    return "\n".join(lines)


def markdown_intro(rows, meta) -> list[str]:
    load = lambda k: "/".join(f"{v:.2f}" for v in meta[k]) if meta.get(k) else "?"
    size = meta["size"]
    return [
        f"Accuracy against time, {size} x {size}, mean over scenes ({', '.join(sorted({r['scene'] for r in rows}))}).",
        f"Adapter: {meta['adapter']}; machine: {meta['machine']}.",
        f"Command: `{meta['command']}` (git {meta.get('git')}; {meta['elapsed_s']:.0f} s).",
        f"Load average (1/5/15 min) at the start {load('loadavg_start')}, at the end {load('loadavg_end')}: "
        "(work of other processes on the same cores lengthens the times of the rows it overlaps: times are noisy).",
        f"Truth: ray tracing, {meta['truth_samples']} samples/pixel; mean per-pixel stderr of the truth: "
        + ", ".join(
            f"{est} {np.mean([r['truth_stderr'] for r in rows if r['estimator'] == est]):.4f}" for est in ESTIMATORS
        )
        + ".",
        "Time: GPU timestamps, median of the timed renders, summed over every pass (G-buffer, AO pass, blur) for "
        "HBAO/GTAO rows; wall time for ray-tracing rows.  AO pass = every pass between the G-buffer render "
        "pass(es) and the blur (linearize, downsample, HBAO, upsample).  "
        "Error: final full-resolution AO minus truth over hit pixels.  "
        "* = on the Pareto front (time, mean |e|) of its estimator; + = on the front of the GPU settings alone, "
        "every resolution (what a Settings preset can pick).",
        "",
    ]


def _ms(v) -> str:
    return "" if v is None or not math.isfinite(v) else f"{v:.1f}"


def estimator_table(summ, est) -> list[str]:
    """The markdown table of one estimator's settings, fastest first."""
    estimand, att = ESTIMATORS[est]
    lines = [
        f"**{est}** (against the {estimand} estimand, {'W(t)' if att else 'hard radius'})",
        "",
        "| setting | resolution | time ms | AO pass ms | blur ms | wall ms | mean abs | RMSE | p99 | |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- |",
    ]
    for s in sorted((s for s in summ if s["estimator"] == est), key=lambda s: s["time_ms"]):
        lines.append(
            f"| {s['setting']} | {s['resolution'] or ''} | {_ms(s['time_ms'])} | {_ms(s['ao_ms'])} | "
            f"{_ms(s['blur_ms'])} | {_ms(s['wall_ms'])} | {s['mae']:.4f} | {s['rmse']:.4f} | {s['p99']:.3f} | "
            f"{'*' if s['pareto'] else ''}{'+' if s['pareto_settings'] else ''} |"
        )
    return lines + [""]


def resolution_table(summ) -> list[str]:
    """Each family measured at every resolution: time and mean |e| at full, half, quarter."""
    lines = [
        "**Resolution** (the same setting at each Settings.resolution: GPU ms / mean abs)",
        "",
        "| setting | estimator | " + " | ".join(RESOLUTIONS) + " |",
        "| --- | --- |" + " ---: |" * len(RESOLUTIONS),
    ]
    for est in ESTIMATORS:
        by = {}
        for s in summ:
            if s["estimator"] == est and s["method"] == "gpu":
                by.setdefault(s["family"], {})[s["resolution"]] = s
        for fam, at in by.items():
            if len(at) == len(RESOLUTIONS):
                cells = [f"{_ms(at[res]['time_ms'])} / {at[res]['mae']:.4f}" for res in RESOLUTIONS]
                lines.append(f"| {fam} | {est} | " + " | ".join(cells) + " |")
    return lines + [""]


def preset_tables(rows, presets) -> list[str]:
    """The markdown tables of the presets: mean over the scenes, then per scene."""
    lines = [
        "**Presets** (Settings.preset(name), in bold at its own resolution, then at the others; mean over the "
        "scenes; ray tracer: time its Monte Carlo estimate needs for the same mean |e| against the same truth)",
        "",
        "| preset | resolution | estimator (estimand) | time ms | AO pass ms | blur ms | wall ms | mean abs | RMSE "
        "| p99 | ray tracer ms, same error |",
        "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for p in presets:
        b = "**" if p["own"] else ""
        lines.append(
            f"| {b}{p['preset']}{b} | {b}{p['resolution']}{b} | {p['estimator']} ({ESTIMATORS[p['estimator']][0]}) "
            f"| {_ms(p['time_ms'])} | {_ms(p['ao_ms'])} | {_ms(p['blur_ms'])} | {_ms(p['wall_ms'])} | "
            f"{p['mae']:.4f} | {p['rmse']:.4f} | {p['p99']:.3f} | {_ms(p['raytrace_ms_same_error'])} |"
        )
    scenes = sorted({r["scene"] for r in rows})
    lines += [
        "",
        "Presets per scene, at their own resolution (mean abs error; GPU ms):",
        "",
        "| preset | estimator | " + " | ".join(scenes) + " |",
        "| --- | --- |" + " ---: |" * len(scenes),
    ]
    for p in (p for p in presets if p["own"]):
        cells = []
        for sc in scenes:
            m = [
                r
                for r in rows
                if r["scene"] == sc and r["estimator"] == p["estimator"] and r["setting"] == f"preset {p['preset']}"
            ]
            cells.append(f"{m[0]['mae']:.4f} ({_ms(m[0]['gpu_ms'])} ms)" if m else "")
        lines.append(f"| {p['preset']} | {p['estimator']} | " + " | ".join(cells) + " |")
    return lines + [""]


def variant_pairs(rows) -> list[tuple[dict, dict]]:
    """(preset row, the same preset's +VARIANT row) of each scene and estimator."""
    plain = {(r["scene"], r["estimator"], r["setting"]): r for r in rows if r["method"] == "gpu"}
    pairs = []
    for r in rows:
        words = r["setting"].split()
        if r["method"] == "gpu" and len(words) == 3 and words[0] == "preset" and words[2].startswith("+"):
            base = plain.get((r["scene"], r["estimator"], f"preset {words[1]}"))
            if base is not None:
                pairs.append((base, r))
    return pairs


def variant_summary(rows) -> list[dict]:
    """Per (estimator, preset, variant): mean |e| and GPU time of the preset and of the
    variant, mean over the scenes, their ratios, and the same per scene."""
    groups: dict = {}
    for base, var in variant_pairs(rows):
        key = (base["estimator"], base["setting"].split()[1], var["setting"].split()[2][1:])
        groups.setdefault(key, []).append((base, var))
    out = []
    for (est, preset, tag), pairs in groups.items():
        m = lambda which, k, pairs=pairs: float(np.mean([p[which][k] for p in pairs]))
        per_scene = {
            b["scene"]: dict(
                mae=b["mae"],
                mae_variant=v["mae"],
                mae_ratio=v["mae"] / b["mae"] if b["mae"] > 0 else None,
                time_ratio=v["gpu_ms"] / b["gpu_ms"] if b["gpu_ms"] and b["gpu_ms"] > 0 else None,
                layers_used=v.get("layers_used"),
            )
            for b, v in pairs
        }
        mae0, mae1, t0, t1 = m(0, "mae"), m(1, "mae"), m(0, "gpu_ms"), m(1, "gpu_ms")
        out.append(
            dict(
                estimator=est,
                preset=preset,
                variant=tag,
                mae=mae0,
                mae_variant=mae1,
                mae_ratio=mae1 / mae0 if mae0 > 0 else None,
                time_ms=t0,
                time_ms_variant=t1,
                time_ratio=t1 / t0 if t0 > 0 else None,
                per_scene=per_scene,
            )
        )
    return out


def _ratio(v) -> str:
    return "" if v is None or not math.isfinite(v) else f"{v:.2f}"


def variant_tables(rows) -> list[str]:
    """What each variant (a second depth layer, the automatic choice, a guard band) gains
    and costs on each preset: mean over the scenes, then the error ratio per scene."""
    summ = variant_summary(rows)
    if not summ:
        return []
    scenes = sorted({r["scene"] for r in rows})
    lines = [
        "**Variants** (each preset at its own resolution with one setting changed: +L1 / +L2 = layers 1 / 2, "
        "+Lauto = layers 'auto', +gb0.25 = guard_band 0.25, +mips = depth_mips; mean over the scenes; "
        "ratio = variant / preset)",
        "",
        "| preset | variant | estimator | mean abs | variant mean abs | error ratio | ms | variant ms | time ratio | "
        + " | ".join(f"{sc} error ratio" for sc in scenes)
        + " |",
        "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |" + " ---: |" * len(scenes),
    ]
    for v in summ:
        cells = []
        for sc in scenes:
            x = v["per_scene"].get(sc)
            picked = f" (L{x['layers_used']})" if x and v["variant"] == "Lauto" else ""
            cells.append(_ratio(x["mae_ratio"]) + picked if x else "")
        lines.append(
            f"| {v['preset']} | +{v['variant']} | {v['estimator']} | {v['mae']:.4f} | {v['mae_variant']:.4f} | "
            f"{_ratio(v['mae_ratio'])} | {_ms(v['time_ms'])} | {_ms(v['time_ms_variant'])} | "
            f"{_ratio(v['time_ratio'])} | " + " | ".join(cells) + " |"
        )
    return lines + [""]


def layer_pairs(rows) -> dict:
    """Per (estimator, preset): per scene, the preset's one-layer and two-layer rows (the
    preset itself where it has that many layers, else its +L1 / +L2 variant)."""
    gpu = [r for r in rows if r["method"] == "gpu" and r["setting"].startswith("preset ") and "@" not in r["setting"]]
    out: dict = {}
    for r in gpu:
        words = r["setting"].split()
        layers = {"+L1": 1, "+L2": 2}.get(words[2]) if len(words) == 3 else PRESETS[words[1]].get("layers", 1)
        if layers in (1, 2):
            out.setdefault((r["estimator"], words[1]), {}).setdefault(r["scene"], {})[layers] = r
    return {k: v for k, v in out.items() if all(len(x) == 2 for x in v.values())}


def layer_tables(rows) -> list[str]:
    """Two layers against one, per preset (its own resolution and sampling): mean |e| and
    GPU time, their ratios, and the error ratio per scene (the second layer's targets)."""
    pairs = layer_pairs(rows)
    if not pairs:
        return []
    scenes = sorted({r["scene"] for r in rows})
    lines = [
        "**Two layers against one** (each preset with layers=1 and layers=2; mean over the scenes)",
        "",
        "| preset | estimator | 1 layer mean abs | 2 layers | error ratio | 1 layer ms | 2 layers ms | time ratio | "
        + " | ".join(f"{sc} 1 -> 2 (ratio)" for sc in scenes)
        + " |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |" + " ---: |" * len(scenes),
    ]
    for (est, preset), per in pairs.items():
        m = lambda n, k, per=per: float(np.mean([x[n][k] for x in per.values()]))
        cells = [
            f"{per[sc][1]['mae']:.4f} -> {per[sc][2]['mae']:.4f} ({per[sc][2]['mae'] / per[sc][1]['mae']:.2f})"
            if sc in per
            else ""
            for sc in scenes
        ]
        lines.append(
            f"| {preset} | {est} | {m(1, 'mae'):.4f} | {m(2, 'mae'):.4f} | {m(2, 'mae') / m(1, 'mae'):.2f} | "
            f"{_ms(m(1, 'gpu_ms'))} | {_ms(m(2, 'gpu_ms'))} | {m(2, 'gpu_ms') / m(1, 'gpu_ms'):.2f} | "
            + " | ".join(cells)
            + " |"
        )
    return lines + [""]


RES_COLOUR = {"full": "tab:blue", "half": "tab:orange", "quarter": "tab:purple"}


def plot_png(summ, meta) -> bytes | None:
    """The two panels as PNG bytes (the command and adapter in the title and the PNG's
    text chunks), or None without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib missing (pip install '.[bench]' in the clone): no plot")
        return None
    fig, axes = plt.subplots(1, 2, figsize=(13, 5.5), sharey=False)
    for ax, est in zip(axes, ESTIMATORS, strict=False):
        plot_panel(ax, [s for s in summ if s["estimator"] == est], est, meta["size"])
    fig.suptitle(f"{meta['adapter']}\n{meta['command']}", fontsize=7)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Description": meta["command"], "Source": meta["adapter"]})
    plt.close(fig)
    return buf.getvalue()


def plot_panel(ax, sel, est, size):
    """One estimator's error-against-time scatter: settings by resolution, ray tracer, fronts, presets."""
    for res, col in RES_COLOUR.items():
        pts = [s for s in sel if s["method"] == "gpu" and s["resolution"] == res]
        xy = ([s["time_ms"] for s in pts], [s["mae"] for s in pts])
        ax.scatter(*xy, marker="o", c=col, label=f"HBAO/GTAO settings, {res} resolution", alpha=0.7, s=18)
    rt = [s for s in sel if s["method"] == "raytrace"]
    ax.scatter([s["time_ms"] for s in rt], [s["mae"] for s in rt], marker="s", c="tab:red", label="ray tracer (spp)")
    for key, style, col, name in (("pareto", "--", "k", "Pareto front"), ("pareto_settings", ":", "tab:gray", "")):
        f = sorted((s for s in sel if s[key]), key=lambda s: s["time_ms"])
        ax.plot([s["time_ms"] for s in f], [s["mae"] for s in f], style, c=col, lw=1, label=name or "front of settings")
    last = 0.0  # label a front point only 25% or more to the right of the last labelled one: legible
    for s in sorted(
        (s for s in sel if s["pareto_settings"] and "preset" not in s["setting"]), key=lambda s: s["time_ms"]
    ):
        if s["time_ms"] >= 1.25 * last:
            ax.annotate(s["setting"], (s["time_ms"], s["mae"]), fontsize=6, xytext=(3, 4), textcoords="offset points")
            last = s["time_ms"]
    var = [s for s in sel if s["setting"].startswith("preset") and "+" in s["setting"]]
    ax.scatter(
        [s["time_ms"] for s in var],
        [s["mae"] for s in var],
        marker="D",
        s=22,
        facecolors="none",
        edgecolors="darkgreen",
        label="presets with one setting changed (+L1, +L2, +Lauto, +gb0.25, +mips)",
    )
    pre = [s for s in sel if s["setting"].startswith("preset") and "@" not in s["setting"] and "+" not in s["setting"]]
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
        pos = (s["time_ms"], s["mae"])
        ax.annotate(
            s["setting"].split()[1], pos, fontsize=8, color="darkgreen", xytext=(4, -10), textcoords="offset points"
        )
    for s in rt:
        spp = s["setting"].replace("raytrace ", "")
        ax.annotate(
            spp, (s["time_ms"], s["mae"]), fontsize=7, color="tab:red", xytext=(4, 2), textcoords="offset points"
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("time per frame, ms (GPU timestamps, all passes; ray tracer: wall)")
    ax.set_ylabel("mean |AO - truth| over hit pixels")
    ax.set_title(f"{est} vs {ESTIMATORS[est][0]} truth, {size}x{size}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)


if __name__ == "__main__":
    sys.exit(main())
