"""Accuracy over the corpus of real models (benchmarks/corpus/): presets, layers and
resolutions, HBAO and GTAO, against ray-traced truth, per kind of model and per split.

    python benchmarks/corpus_accuracy.py                 # the committed run (see PLAN), writes the results
    python benchmarks/corpus_accuracy.py --quick         # 2 models, 64 x 64, 16 rays, a temporary folder
    python benchmarks/corpus_accuracy.py --replot        # tables, checks and picture from the committed JSON
    python benchmarks/corpus_accuracy.py --layer2-study diagnosis,thickness,probe   # why layer 2 hurts (below)

For every model of benchmarks/corpus/corpus.json, camera and image size of the plan,
and estimator ('hbao' scored against the ray-traced 'uniform' estimand with
W(t) = 1 - t^2/R^2, 'gtao' against 'cosine' with a hard radius R, as in
benchmarks/accuracy_vs_time.py), every setting of SETTINGS is rendered through
hbao_wgpu.Renderer (the first render of a setting at a size is a discarded warm-up,
then one timed render) and scored over the hit pixels: mean |error|, bias (mean
error), RMSE; GPU time is the sum of the passes' timestamp times.  Truth images are
cached per (model, camera, size, estimand, rays) in benchmarks/corpus_cache/
(git-ignored).

Outputs of the committed run: benchmarks/results/corpus_accuracy.json (every row,
the summaries per split x kind x size x estimator x setting, and the issue #25
checks on the held-out part), docs/img/corpus_pareto.png (error against GPU time,
one front per kind) and the tables of docs/accuracy-corpus.md between its
``<!-- table:corpus -->`` markers.  Any other run writes into --out-dir or a new
temporary folder.

--layer2-study: where and why a second layer changes the error, on the tuning part
only, at --study-sizes (the truth cache of a run at those sizes is needed), into
benchmarks/results/corpus_layer2_study.json (or --out-dir):
  diagnosis (the first size): 'high' with layers 1 and 2, both estimators: per image
    'recovered' = mean over hit pixels of max(e1, 0) - max(e2, 0) (occlusion layer 2
    adds where one layer was too open), 'overdark' = mean of min(e1, 0) - min(e2, 0)
    (darkening where one layer was already too dark), e = AO - truth;
  thickness (each size): HBAO 'high' with layers=2 over THICKNESS_GRID, values of
    hbao_wgpu.params THIN_LAYER, LONE_LAYER, UNKNOWN_DEPTH (set on the module before
    the pipelines are built), mean |error| per kind;
  probe: the 'auto' decision replayed offline against LAYER_PROBE_SHARE from the
    committed results (each 'auto' row keeps the probe's share): per threshold, how
    far 'auto' lands above the better of 1 and 2 layers, both splits.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CODE = Path(os.environ.get("HBAO_CODE", REPO))  # HBAO_CODE: a snapshot of the package to measure
if (CODE / "hbao_wgpu").is_dir():
    sys.path.insert(0, str(CODE))

import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from hbao_wgpu import Camera, Settings  # noqa: E402
from hbao_wgpu.validation.raytrace import RayScene, trace_ao  # noqa: E402

CORPUS = REPO / "benchmarks" / "corpus"
CACHE = REPO / "benchmarks" / "corpus_cache"
RESULTS = REPO / "benchmarks" / "results" / "corpus_accuracy.json"
PLOT = REPO / "docs" / "img" / "corpus_pareto.png"
DOC = REPO / "docs" / "accuracy-corpus.md"
SCHEMA = 1

ESTIMATORS = {"hbao": ("uniform", True), "gtao": ("cosine", False)}
PRESET_NAMES = ("low", "medium", "high", "ultra")
#: (size label, width, height, cameras, rays, models: None = all, else names).  1080p traces
#: 512 rays: at 128 the truth's own noise was as large as the steps between the presets
#: (docs/accuracy-corpus.md, "How it was measured").
CAMERAS = ("closeup", "framing", "grazing")
PLAN = (
    ("256", 256, 256, CAMERAS, 256, None),
    ("512", 512, 512, ("closeup", "framing"), 256, None),
    ("1080p", 1920, 1080, CAMERAS, 512, ("bunny", "featuretype", "lamp", "nefertiti", "cycloidal", "scorpion")),
)
QUICK_PLAN = (("64", 64, 64, ("framing",), 16, ("plate_holes", "idler_riser")),)


def settings_rows(quick: bool) -> list[tuple[str, dict]]:
    """(label, preset, overrides): every preset with layers 1, 2 and 'auto' at its own
    resolution (a preset's resolution 'auto' resolves per image size, by its
    ao_min_side), and at each named resolution with its own layers (one equal to the
    own resolution is scored from the same render)."""
    from hbao_wgpu.settings import PRESETS, RESOLUTIONS

    if quick:
        return [
            ("low L1", "low", dict(layers=1)),
            ("low L2", "low", dict(layers=2)),
            ("low Lauto", "low", dict(layers="auto")),
        ]
    rows = []
    for p in PRESET_NAMES:
        own = PRESETS[p].get("resolution", "auto")
        rows += [(f"{p} L{n}", p, dict(layers=n)) for n in (1, 2, "auto")]
        rows += [(f"{p} @{res}", p, dict(resolution=res)) for res in RESOLUTIONS if res != own]
    return rows


def load_corpus() -> dict:
    return json.loads((CORPUS / "corpus.json").read_text())


def camera_of(doc: dict, cam: dict, width: int, height: int) -> Camera:
    return Camera(
        eye=cam["eye"],
        target=cam["target"],
        fov_y_deg=cam["fov_y_deg"],
        near=doc["near"],
        far=doc["far"],
        width=width,
        height=height,
    )


def make_settings(radius: float, est: str, preset: str, over: dict) -> Settings:
    _, att = ESTIMATORS[est]
    return Settings.preset(preset, radius=radius, estimator=est, attenuation=att, **over)


def truth(cache: Path, rs, name, cam_name, size, camera, radius, est, rays) -> dict:
    """The ray-traced truth (ao, hit, stderr), from the cache when it holds it."""
    estimand, att = ESTIMATORS[est]
    f = cache / f"{name}_{cam_name}_{size}_{estimand}_{rays}.npz"
    if f.is_file():
        z = np.load(f)
        return dict(ao=z["ao"], hit=z["hit"], stderr=float(z["stderr"]), time_s=float(z["time_s"]))
    t = trace_ao(rs, camera, radius, samples=rays, estimand=estimand, attenuation=att, seed=1)
    out = dict(ao=t["ao"], hit=t["hit"], stderr=float(t["stderr"][t["hit"]].mean()), time_s=t["time_s"])
    cache.mkdir(parents=True, exist_ok=True)
    tmp = f.with_name(f.stem + ".tmp.npz")
    np.savez_compressed(tmp, **out)
    os.replace(tmp, f)
    return out


def errors(ao, tr) -> dict:
    e = ao.astype(np.float64)[tr["hit"]] - tr["ao"][tr["hit"]]
    return dict(mae=float(np.abs(e).mean()), bias=float(e.mean()), rmse=float(np.sqrt(np.mean(e * e))))


def measure(args, plan, rows_todo, cache: Path) -> list[dict]:
    from hbao_wgpu.gpu import Renderer

    doc = load_corpus()
    r = Renderer()
    warm = set()
    out = []
    models = [m for m in doc["models"] if not args.models or m["name"] in args.models.split(",")]
    for size, w, h, cams, rays, only in plan:
        for m in models:
            if only is not None and m["name"] not in only:
                continue
            mesh = trimesh.load(CORPUS / m["file"], force="mesh", process=False)
            rs = RayScene(mesh)
            for cam in (c for c in m["cameras"] if c["name"] in cams):
                camera = camera_of(doc, cam, w, h)
                for est in ESTIMATORS:
                    t0 = time.perf_counter()
                    tr = truth(cache, rs, m["name"], cam["name"], size, camera, m["radius"], est, rays)
                    t_truth = time.perf_counter() - t0
                    done: dict = {}  # a setting equal to one rendered before (high @full = ultra) is not rendered again
                    for lbl, preset, over in rows_todo:
                        s = make_settings(m["radius"], est, preset, over)
                        if s not in done:
                            key = (size, s.replace(radius=1.0))  # the pipelines do not depend on R
                            if key not in warm:
                                r.render(mesh, camera, s)  # warm-up: pipeline compilation
                                warm.add(key)
                            done[s] = r.render(mesh, camera, s)
                        res = done[s]
                        times = res.times_ms or {}
                        out.append(
                            dict(
                                model=m["name"],
                                kind=m["kind"],
                                split=m["split"],
                                camera=cam["name"],
                                size=size,
                                estimator=est,
                                setting=lbl,
                                preset=preset,
                                layers=s.layers,
                                layers_used=res.layers,
                                layer_share=res.layer_share,
                                resolution=s.resolution,
                                resolution_used=res.resolution,
                                rays=rays,
                                truth_stderr=tr["stderr"],
                                hit_pixels=int(tr["hit"].sum()),
                                gpu_ms=float(sum(times.values())) if times else None,
                                wall_ms=float(res.wall_ms),
                                **errors(res.ao, tr),
                            )
                        )
                    print(
                        f"{size:>5s} {m['name']:14s} {cam['name']:8s} {est}: truth {t_truth:5.1f} s, "
                        f"{len(rows_todo)} settings",
                        flush=True,
                    )
    return out


# ------------------------------------------------------------------ summaries


def mean(xs):
    xs = [x for x in xs if x is not None]
    return float(np.mean(xs)) if xs else None


def summarise(rows: list[dict]) -> list[dict]:
    """Means per (split, kind, size, estimator, setting), kind 'all' over every kind
    (each image weighs the same)."""
    groups: dict = {}
    for row in rows:
        for kind in (row["kind"], "all"):
            groups.setdefault((row["split"], kind, row["size"], row["estimator"], row["setting"]), []).append(row)
    return [
        dict(
            split=sp,
            kind=k,
            size=sz,
            estimator=est,
            setting=lbl,
            images=len(g),
            mae=mean([x["mae"] for x in g]),
            bias=mean([x["bias"] for x in g]),
            gpu_ms=mean([x["gpu_ms"] for x in g]),
            two_layer_share=mean([float(x["layers_used"] == 2) for x in g]),
        )
        for (sp, k, sz, est, lbl), g in groups.items()
    ]


def by_image(rows):
    """{(model, camera, size, estimator): {setting: row}}."""
    out: dict = {}
    for row in rows:
        out.setdefault((row["model"], row["camera"], row["size"], row["estimator"]), {})[row["setting"]] = row
    return out


def own(preset: str) -> str:
    """The label of a preset as shipped (its own layers and resolution)."""
    from hbao_wgpu.settings import PRESETS

    return f"{preset} L{PRESETS[preset].get('layers', 1)}"


def same_rung(lower: str, upper: str, size: str) -> bool:
    """Whether two presets march the same settings at one of the plan's sizes (the ladder
    is shorter there: ultra from 1024 px is high), so no step between them is asked for."""
    w, h = next((p[1], p[2]) for p in PLAN + QUICK_PLAN if p[0] == size)
    a, b = (Settings.preset(n).for_size(w, h).replace(ao_min_side=0, ao_coarsest="quarter") for n in (lower, upper))
    return a == b


def checks(rows: list[dict], split: str = "heldout") -> dict:
    """Issue #25's done-criteria on one split, per size: 'auto' within 0.001 of the better
    of 1 and 2 layers (per image and preset); GTAO's two-layer |bias| <= 0.01 wherever
    one layer's is; each preset >= 5% more accurate on average than the one below (where
    the two differ: same_rung); high
    <= 0.015 mean |error| on every model (mean over its cameras)."""
    rows = [r for r in rows if r["split"] == split]
    sizes = list(dict.fromkeys(r["size"] for r in rows))
    out = {}
    for size in sizes:
        imgs = {k: v for k, v in by_image(rows).items() if k[2] == size}
        auto_excess, bias_fail, bias_n = [], [], 0
        for (model, cam, _, est), rs in imgs.items():
            for p in PRESET_NAMES:
                trio = [rs.get(f"{p} L{n}") for n in (1, 2, "auto")]
                if None in trio:
                    continue
                one, two, auto = trio
                excess = auto["mae"] - min(one["mae"], two["mae"])
                auto_excess.append(dict(model=model, camera=cam, estimator=est, preset=p, excess=excess))
                if est == "gtao" and abs(one["bias"]) <= 0.01:
                    bias_n += 1
                    if abs(two["bias"]) > 0.01:
                        bias_fail.append(dict(model=model, camera=cam, preset=p, bias1=one["bias"], bias2=two["bias"]))
        worst = sorted(auto_excess, key=lambda d: -d["excess"])
        ladder = {}
        for est in ESTIMATORS:
            maes = [mean([r["mae"] for r in rows if r["size"] == size and r["estimator"] == est
                          and r["setting"] == own(p)]) for p in PRESET_NAMES]  # fmt: skip
            steps = [
                dict(
                    lower=a,
                    upper=b,
                    gain=(ma - mb) / ma if ma and mb is not None else None,
                    same=same_rung(a, b, size),
                )
                for a, b, ma, mb in zip(PRESET_NAMES, PRESET_NAMES[1:], maes, maes[1:], strict=False)
            ]
            ladder[est] = dict(mae=dict(zip(PRESET_NAMES, maes, strict=False)), steps=steps)
        high = {}
        for est in ESTIMATORS:
            per_model: dict = {}
            for r in rows:
                if r["size"] == size and r["estimator"] == est and r["setting"] == own("high"):
                    per_model.setdefault(r["model"], []).append(r["mae"])
            high[est] = {k: float(np.mean(v)) for k, v in per_model.items()}
        out[size] = dict(
            auto=dict(
                cases=len(auto_excess),
                over_0001=sum(d["excess"] > 0.001 for d in auto_excess),
                max_excess=worst[0]["excess"] if worst else None,
                worst=worst[:5],
                holds=all(d["excess"] <= 0.001 for d in auto_excess),
            ),
            gtao_bias=dict(cases=bias_n, failures=bias_fail, holds=not bias_fail),
            ladder=dict(
                **ladder,
                holds=all(
                    s["same"] or (s["gain"] is not None and s["gain"] >= 0.05)
                    for e in ladder.values()
                    for s in e["steps"]
                ),
            ),
            high=dict(
                per_model=high,
                over_0015=sorted({m for e in high.values() for m, v in e.items() if v > 0.015}),
                holds=all(v <= 0.015 for e in high.values() for v in e.values()),
            ),
        )
    return out


# ------------------------------------------------------------------ outputs


def pareto(points):
    order = sorted(range(len(points)), key=lambda i: points[i])
    best, front = math.inf, []
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


def plot(summary, path: Path, meta) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = list(dict.fromkeys(s["size"] for s in summary))[:2]
    kinds = sorted({s["kind"] for s in summary} - {"all"})
    fig, axes = plt.subplots(len(sizes), 2, figsize=(11, 4.2 * len(sizes)), squeeze=False)
    colors = dict(zip(kinds, plt.cm.tab10.colors, strict=False))
    for i, size in enumerate(sizes):
        for j, est in enumerate(ESTIMATORS):
            ax = axes[i][j]
            for kind in kinds:
                sel = [
                    s
                    for s in summary
                    if s["size"] == size and s["estimator"] == est and s["kind"] == kind and s["split"] == "tuning"
                ]
                held = {
                    s["setting"]: s
                    for s in summary
                    if s["size"] == size and s["estimator"] == est and s["kind"] == kind and s["split"] == "heldout"
                }
                pts = [(s["gpu_ms"], s["mae"]) for s in sel if s["gpu_ms"]]
                if not pts:
                    continue
                ax.scatter(*zip(*pts, strict=False), s=9, color=colors[kind], alpha=0.35)
                front = [sel[k] for k in pareto(pts)]
                ax.plot([s["gpu_ms"] for s in front], [s["mae"] for s in front], "-o", ms=3, color=colors[kind],
                        label=f"{kind} (tuning)")  # fmt: skip
                hf = [held[s["setting"]] for s in front if s["setting"] in held]
                if hf:
                    ax.plot([s["gpu_ms"] for s in hf], [s["mae"] for s in hf], "--", lw=1, color=colors[kind])
            ax.set_xscale("log")
            ax.set_yscale("log")
            ax.set_xlabel("GPU time, ms (lavapipe)")
            ax.set_ylabel("mean |error|")
            ax.set_title(f"{est.upper()} at {size}: front per kind, tuning (dashed: held-out)", fontsize=10)
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
    fig.suptitle(f"Corpus accuracy against time ({meta.get('adapter', '')})", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def fmt(v, d=4):
    return "–" if v is None else f"{v:.{d}f}"


def tables(doc: dict) -> str:
    """The markdown tables of docs/accuracy-corpus.md: per size and estimator, layers
    1 / 2 / auto per kind and preset (tuning | held-out), the presets and resolutions
    overall, and the checks."""
    summ = {(s["split"], s["kind"], s["size"], s["estimator"], s["setting"]): s for s in doc["summary"]}
    sizes = list(dict.fromkeys(s["size"] for s in doc["summary"]))
    kinds = sorted({s["kind"] for s in doc["summary"]} - {"all"}) + ["all"]
    settings = list(dict.fromkeys(s["setting"] for s in doc["summary"]))
    cell = lambda sp, k, sz, e, lbl, key="mae": fmt(summ.get((sp, k, sz, e, lbl), {}).get(key))
    out = []
    for size in sizes:
        for est in ESTIMATORS:
            out.append(
                f"\n#### {est.upper()} at {size}: mean |error| by kind, layers 1 / 2 / auto (tuning · held-out)\n"
            )
            presets = [p for p in PRESET_NAMES if f"{p} L1" in settings]
            out.append("| kind | " + " | ".join(f"{p} L1 | {p} L2 | {p} auto" for p in presets) + " |")
            out.append("| --- |" + " --- |" * (3 * len(presets)))
            for k in kinds:
                cells = []
                for p in presets:
                    for n in (1, 2, "auto"):
                        lbl = f"{p} L{n}"
                        cells.append(f"{cell('tuning', k, size, est, lbl)} · {cell('heldout', k, size, est, lbl)}")
                out.append(f"| {k} | " + " | ".join(cells) + " |")
            out.append(f"\n{est.upper()} at {size}, all kinds: every setting (tuning · held-out)\n")
            out.append("| setting | mean abs error | bias | GPU ms | share of images on 2 layers |")
            out.append("| --- | --- | --- | --- | --- |")
            for lbl in settings:
                t, h = summ.get(("tuning", "all", size, est, lbl)), summ.get(("heldout", "all", size, est, lbl))
                if not t and not h:
                    continue
                t, h = t or {}, h or {}
                out.append(
                    f"| {lbl} | {fmt(t.get('mae'))} · {fmt(h.get('mae'))} | {fmt(t.get('bias'))} · {fmt(h.get('bias'))}"
                    f" | {fmt(t.get('gpu_ms'), 0)} · {fmt(h.get('gpu_ms'), 0)}"
                    f" | {fmt(t.get('two_layer_share'), 2)} · {fmt(h.get('two_layer_share'), 2)} |"
                )
    out.append("\n#### Issue #25's done-criteria on the held-out part\n")
    out.append(
        "| size | auto within 0.001 of the better layer count | GTAO 2-layer abs(bias) <= 0.01 where 1 layer's is "
        "| each preset >= 5% better than the one below | high <= 0.015 on every model |"
    )
    out.append("| --- | --- | --- | --- | --- |")
    for size, c in doc["checks"]["heldout"].items():
        a, b, lad, hi = c["auto"], c["gtao_bias"], c["ladder"], c["high"]
        gains = "; ".join(
            f"{e}: "
            + ", ".join(
                f"{s['upper']} = {s['lower']}"
                if s.get("same")
                else f"{s['upper']} {fmt(100 * s['gain'] if s['gain'] is not None else None, 1)}%"
                for s in lad[e]["steps"]
            )  # fmt: skip
            for e in ESTIMATORS
        )
        out.append(
            f"| {size} | {'yes' if a['holds'] else 'no'}: {a['over_0001']} of {a['cases']} over, "
            f"worst +{fmt(a['max_excess'])} | {'yes' if b['holds'] else 'no'}: {len(b['failures'])} of {b['cases']} "
            f"fail | {'yes' if lad['holds'] else 'no'}: {gains} | {'yes' if hi['holds'] else 'no'}"
            f"{': over on ' + ', '.join(hi['over_0015']) if hi['over_0015'] else ''} |"
        )
    return "\n".join(out).strip() + "\n"


def update_doc(path: Path, text: str) -> None:
    """Replace what lies between the table markers of `path` (left alone without them)."""
    if not path.is_file():
        return
    src = path.read_text()
    new, n = re.subn(
        r"(<!-- table:corpus -->\n).*?(<!-- /table:corpus -->)", lambda m: m[1] + text + m[2], src, flags=re.S
    )
    if n:
        path.write_text(new)
        print(f"updated {path}")


def write_outputs(doc: dict, out_dir: Path | None) -> None:
    json_path, plot_path, doc_path = (
        (RESULTS, PLOT, DOC)
        if out_dir is None
        else (out_dir / "corpus_accuracy.json", out_dir / "corpus_pareto.png", out_dir / "accuracy-corpus.md")
    )
    json_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = json_path.with_name(json_path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n")
    os.replace(tmp, json_path)
    print(f"wrote {json_path}")
    plot(doc["summary"], plot_path, doc["meta"])
    text = tables(doc)
    if out_dir is not None:
        doc_path.write_text("<!-- table:corpus -->\n" + text + "<!-- /table:corpus -->\n")
    else:
        update_doc(doc_path, text)


# ------------------------------------------------------------------ --layer2-study

STUDY = REPO / "benchmarks" / "results" / "corpus_layer2_study.json"
THICKNESS_NAMES = ("THIN_LAYER", "LONE_LAYER", "UNKNOWN_DEPTH")
#: THIN_LAYER x LONE_LAYER with UNKNOWN_DEPTH 0.5, and the shipped pair with UNKNOWN_DEPTH 0.25
THICKNESS_GRID = [(t, lo, 0.5) for t in (0.1, 0.2, 0.3) for lo in (0.2, 0.3, 0.5)] + [(0.2, 0.3, 0.25)]
PROBE_SHARES = (0.0, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.03, 0.05, 0.08, 0.12, 0.2, 1.1)


def _tuning_images(doc: dict, size: str):
    """(model, mesh, camera entry, Camera, truth per estimator) of the tuning part at `size`, from the cache."""
    label, w, h, cams, rays, only = next(p for p in PLAN if p[0] == size)
    for m in doc["models"]:
        if m["split"] != "tuning" or (only is not None and m["name"] not in only):
            continue
        mesh = trimesh.load(CORPUS / m["file"], force="mesh", process=False)
        for cam in (c for c in m["cameras"] if c["name"] in cams):
            tr = {}
            for est, (estimand, _) in ESTIMATORS.items():
                z = np.load(CACHE / f"{m['name']}_{cam['name']}_{label}_{estimand}_{rays}.npz")
                tr[est] = dict(ao=z["ao"], hit=z["hit"])
            yield m, mesh, cam, camera_of(doc, cam, w, h), tr


def study_diagnosis(r, doc: dict, size: str) -> list[dict]:
    out = []
    for m, mesh, cam, camera, truths in _tuning_images(doc, size):
        for est, tr in truths.items():
            hit, t = tr["hit"], tr["ao"][tr["hit"]].astype(np.float64)
            e1, e2 = (
                r.render(mesh, camera, make_settings(m["radius"], est, "high", dict(layers=n))).ao[hit] - t
                for n in (1, 2)
            )
            out.append(
                dict(
                    model=m["name"],
                    kind=m["kind"],
                    camera=cam["name"],
                    estimator=est,
                    mae1=float(np.abs(e1).mean()),
                    mae2=float(np.abs(e2).mean()),
                    bias1=float(e1.mean()),
                    bias2=float(e2.mean()),
                    recovered=float((np.maximum(e1, 0) - np.maximum(e2, 0)).mean()),
                    overdark=float((np.minimum(e1, 0) - np.minimum(e2, 0)).mean()),
                )
            )
            print(f"diagnosis {m['name']:14s} {cam['name']:8s} {est}: {out[-1]['mae1']:.4f} -> {out[-1]['mae2']:.4f}")
    return out


def study_thickness(r, doc: dict, size: str) -> list[dict]:
    import hbao_wgpu.params as params

    todo = list(_tuning_images(doc, size))
    names = THICKNESS_NAMES
    saved = tuple(getattr(params, n) for n in names)
    out = []
    try:
        for values in THICKNESS_GRID:
            for n, v in zip(names, values, strict=True):
                setattr(params, n, v)
            per_kind: dict = {}
            for m, mesh, _, camera, truths in todo:
                ao = r.render(mesh, camera, make_settings(m["radius"], "hbao", "high", dict(layers=2))).ao
                per_kind.setdefault(m["kind"], []).append(errors(ao, truths["hbao"])["mae"])
            row = dict(zip(names, values, strict=True))
            row.update({k: float(np.mean(v)) for k, v in per_kind.items()})
            row["all"] = float(np.mean([x for v in per_kind.values() for x in v]))
            out.append(row)
            print("thickness", size, values, f"all {row['all']:.5f}")
    finally:
        for n, v in zip(names, saved, strict=True):
            setattr(params, n, v)
    return out


def study_probe(results: dict, split: str) -> list[dict]:
    imgs = by_image([x for x in results["rows"] if x["split"] == split])
    summary = []
    for share in PROBE_SHARES:
        for est in ESTIMATORS:
            ex = []
            for (_, _, _, e), rs in imgs.items():
                for p in PRESET_NAMES:
                    trio = [rs.get(f"{p} L{n}") for n in (1, 2, "auto")]
                    if e != est or None in trio or trio[2]["layer_share"] is None:
                        continue
                    one, two, auto = trio
                    pick = two if auto["layer_share"] >= share else one
                    ex.append(pick["mae"] - min(one["mae"], two["mae"]))
            if ex:
                a = np.array(ex)
                summary.append(
                    dict(share=share, estimator=est, cases=len(a), mean_excess=float(a.mean()),
                         max_excess=float(a.max()), over_0001=int((a > 0.001).sum()))
                )  # fmt: skip
    return summary


def layer2_study(parts: list[str], sizes: list[str], out_path: Path) -> None:
    """The parts at the plan's sizes `sizes`: diagnosis at the first, thickness at each."""
    out = json.loads(out_path.read_text()) if out_path.is_file() else {}
    doc = load_corpus()
    if {"diagnosis", "thickness"} & set(parts):
        from hbao_wgpu.gpu import Renderer

        r = Renderer()
        if "diagnosis" in parts:
            out["diagnosis"] = dict(size=sizes[0], images=study_diagnosis(r, doc, sizes[0]))
        if "thickness" in parts:
            out["thickness"] = {z: study_thickness(r, doc, z) for z in sizes}
    if "probe" in parts:
        results = json.loads(RESULTS.read_text())
        out["probe"] = {sp: study_probe(results, sp) for sp in ("tuning", "heldout")}
    out["code"] = str(CODE) if CODE != REPO else "checkout"
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {out_path}")


def git(*a: str, cwd=REPO) -> str:
    try:
        return subprocess.run(["git", *a], cwd=cwd, capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="2 models, 64 x 64, 16 rays, to a temporary folder")
    ap.add_argument("--models", default=None, help="comma-separated subset of the corpus's models")
    ap.add_argument("--sizes", default=None, help="comma-separated subset of the plan's sizes (256,512,1080p)")
    ap.add_argument("--out-dir", default=None, help="write here (default: the committed files for the full run)")
    ap.add_argument("--replot", action="store_true", help="rewrite tables, checks and picture from the JSON")
    ap.add_argument("--layer2-study", default=None, help="comma-separated parts: diagnosis,thickness,probe")
    ap.add_argument("--study-sizes", default="256,512,1080p", help="the plan's sizes the study renders at")
    args = ap.parse_args(argv)
    os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")
    if args.layer2_study:
        path = Path(args.out_dir) / "corpus_layer2_study.json" if args.out_dir else STUDY
        layer2_study(args.layer2_study.split(","), args.study_sizes.split(","), path)
        return 0
    full = not (args.quick or args.models or args.sizes)
    out_dir = Path(args.out_dir) if args.out_dir else (None if full else Path(tempfile.mkdtemp(prefix="corpus-acc-")))
    if args.replot:
        doc = json.loads(((out_dir or RESULTS.parent) / "corpus_accuracy.json").read_text())
        doc["summary"] = summarise(doc["rows"])
        doc["checks"] = {sp: checks(doc["rows"], sp) for sp in ("heldout", "tuning")}
        write_outputs(doc, out_dir)
        return 0
    plan = QUICK_PLAN if args.quick else tuple(p for p in PLAN if not args.sizes or p[0] in args.sizes.split(","))
    cache = (out_dir / "cache") if args.quick else CACHE
    from hbao_wgpu.gpu import Renderer
    from hbao_wgpu.settings import PRESETS

    info = Renderer().adapter_info
    meta = dict(
        schema=SCHEMA,
        command=shlex.join(["python", "benchmarks/corpus_accuracy.py", *(sys.argv[1:] if argv is None else argv)]),
        git_head=git("rev-parse", "HEAD"),
        code=str(CODE) if CODE != REPO else "checkout",
        code_commit=(CODE / "COMMIT").read_text().strip() if (CODE / "COMMIT").is_file() else None,
        adapter=f"{info.get('device')} ({info.get('adapter_type')}, {info.get('backend_type')})",
        machine=f"{platform.machine()}, {os.cpu_count()} CPU cores",
        plan=[dict(size=p[0], width=p[1], height=p[2], cameras=list(p[3]), rays=p[4], models=p[5]) for p in plan],
        presets={p: PRESETS[p] for p in PRESET_NAMES},  # as measured: a changed preset needs the run again
        load_average_start=list(os.getloadavg()),
        date=time.strftime("%Y-%m-%d %H:%M:%S %z"),
    )
    t0 = time.perf_counter()
    rows = measure(args, plan, settings_rows(args.quick), cache)
    meta["elapsed_s"] = time.perf_counter() - t0
    meta["load_average_end"] = list(os.getloadavg())
    doc = dict(meta=meta, rows=rows, summary=summarise(rows))
    doc["checks"] = {sp: checks(rows, sp) for sp in ("heldout", "tuning")}
    write_outputs(doc, out_dir)
    print(f"done in {meta['elapsed_s']:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
