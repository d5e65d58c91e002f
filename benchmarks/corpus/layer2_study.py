"""Why a second layer hurts on some corpus models, measured on the tuning part only.

    python benchmarks/corpus/layer2_study.py [--size 256] [--out benchmarks/corpus/layer2_study.json]

Needs the truth cache of benchmarks/corpus_accuracy.py (run it first at that size).
Four parts, every one on the tuning part of the corpus:

diagnosis: the 'high' preset with layers 1 and 2, both estimators, every camera:
  per image the change layer 2 makes (d = AO2 - AO1, < 0: darker) split by where it
  lands: on pixels one layer left too open (AO1 > truth: occlusion layer 2 may
  recover) or on pixels one layer already made too dark (AO1 <= truth: any darkening
  there is error).  'recovered' = mean over hit pixels of max(e1, 0) - max(e2, 0),
  'overdark' = mean of min(e1, 0) - min(e2, 0) (e = AO - truth),
  'darkening_on_too_dark' = the share of layer 2's darkening (its negative changes)
  that falls on pixels one layer already made too dark.
facing: the room (a closed box around the camera) with its shell's facing flag as
  built and set to 'unknown' (see facing()).
thickness: HBAO with layers=2 at 'high' for a grid of the thickness constants
  (hbao_wgpu.params THIN_LAYER, LONE_LAYER, UNKNOWN_DEPTH, set on the module before
  the pipelines are built), mean |error| per kind.
probe: the 'auto' decision against LAYER_PROBE_SHARE, offline from
  benchmarks/results/corpus_accuracy.json (each 'auto' row keeps the probe's share):
  for each threshold, how far 'auto' lands above the better of 1 and 2 layers.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

import corpus_accuracy as ca  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402

THIN = (0.05, 0.1, 0.2)
LONE = (0.1, 0.2, 0.3)
DEEP = (0.25, 0.5)
SHARES = (0.005, 0.01, 0.02, 0.03, 0.05, 0.08, 0.12, 0.2, 1.1)


def images(doc, size_label, w, h, cams):
    for m in doc["models"]:
        if m["split"] != "tuning":
            continue
        mesh = trimesh.load(ca.CORPUS / m["file"], force="mesh", process=False)
        for cam in (c for c in m["cameras"] if c["name"] in cams):
            yield m, mesh, cam, ca.camera_of(doc, cam, w, h)


def cached_truth(m, cam, size_label, est, rays):
    estimand, _ = ca.ESTIMATORS[est]
    z = np.load(ca.CACHE / f"{m['name']}_{cam['name']}_{size_label}_{estimand}_{rays}.npz")
    return dict(ao=z["ao"], hit=z["hit"])


def diagnosis(r, doc, plan) -> list[dict]:
    size_label, w, h, cams, rays, _ = plan
    out = []
    for m, mesh, cam, camera in images(doc, size_label, w, h, cams):
        for est in ca.ESTIMATORS:
            tr = cached_truth(m, cam, size_label, est, rays)
            hit, t = tr["hit"], tr["ao"][tr["hit"]].astype(np.float64)
            ao = {
                n: r.render(mesh, camera, ca.make_settings(m["radius"], est, "high", dict(layers=n))).ao for n in (1, 2)
            }
            e1, e2 = ao[1][hit] - t, ao[2][hit] - t
            d = e2 - e1
            too_dark = e1 <= 0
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
                    darkening=float(-d.mean()),
                    darkening_on_too_dark=float(np.minimum(d, 0)[too_dark].sum() / min(np.minimum(d, 0).sum(), -1e-12)),
                    recovered=float((np.maximum(e1, 0) - np.maximum(e2, 0)).mean()),
                    overdark=float((np.minimum(e1, 0) - np.minimum(e2, 0)).mean()),
                )
            )
            print(f"diagnosis {m['name']:14s} {cam['name']:8s} {est}: {out[-1]['mae1']:.4f} -> {out[-1]['mae2']:.4f}")
    return out


def facing(r, doc, plan) -> list[dict]:
    """The room with two layers as built and with its shell's facing flag set to 0 (the
    peel then takes every shell fragment as a front face): the shell is closed, so the
    peel marks the walls seen behind a figure as back faces, and the march takes the
    figure as solid up to the wall.  The flag is set through the renderer's own
    hbao_wgpu.gpu.passes.gbuffer.vertex_orientation, wrapped for this part only."""
    import hbao_wgpu.gpu.passes.gbuffer as passes

    size_label, w, h, cams, rays, _ = plan
    orig = passes.vertex_orientation

    def shell_unknown(v, f):
        o = orig(v, f).copy()
        o[f[-12:].reshape(-1)] = 0  # build_corpus.py appends the room's 12 box faces last
        return o

    out = []
    for m, mesh, cam, camera in images(doc, size_label, w, h, cams):
        if m["name"] != "room":
            continue
        for est in ca.ESTIMATORS:
            tr = cached_truth(m, cam, size_label, est, rays)
            row = dict(camera=cam["name"], estimator=est)
            for name, fn in (("as built", orig), ("shell facing unknown", shell_unknown)):
                passes.vertex_orientation = fn
                try:
                    for n in (1, 2):
                        fresh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)  # no cached upload
                        ao = r.render(fresh, camera, ca.make_settings(m["radius"], est, "high", dict(layers=n))).ao
                        row[f"{name} L{n}"] = ca.errors(ao, tr)
                finally:
                    passes.vertex_orientation = orig
            out.append(row)
            print("facing", cam["name"], est, {k: round(v["mae"], 4) for k, v in row.items() if isinstance(v, dict)})
    return out


def thickness(r, doc, plan) -> list[dict]:
    import hbao_wgpu.params as params

    size_label, w, h, cams, rays, _ = plan
    todo = list(images(doc, size_label, w, h, cams))
    truths = {(m["name"], c["name"]): cached_truth(m, c, size_label, "hbao", rays) for m, _, c, _ in todo}
    saved = (params.THIN_LAYER, params.LONE_LAYER, params.UNKNOWN_DEPTH)
    out = []
    try:
        for thin, lone, deep in itertools.product(THIN, LONE, DEEP):
            params.THIN_LAYER, params.LONE_LAYER, params.UNKNOWN_DEPTH = thin, lone, deep
            per_kind: dict = {}
            for m, mesh, cam, camera in todo:
                tr = truths[m["name"], cam["name"]]
                ao = r.render(mesh, camera, ca.make_settings(m["radius"], "hbao", "high", dict(layers=2))).ao
                per_kind.setdefault(m["kind"], []).append(ca.errors(ao, tr)["mae"])
            row = dict(THIN_LAYER=thin, LONE_LAYER=lone, UNKNOWN_DEPTH=deep)
            row.update({k: float(np.mean(v)) for k, v in per_kind.items()})
            row["all"] = float(np.mean([x for v in per_kind.values() for x in v]))
            out.append(row)
            print(f"thickness THIN {thin} LONE {lone} DEEP {deep}: all {row['all']:.5f}")
    finally:
        params.THIN_LAYER, params.LONE_LAYER, params.UNKNOWN_DEPTH = saved
    return out


def probe(results: dict, split: str) -> list[dict]:
    imgs = ca.by_image([x for x in results["rows"] if x["split"] == split])
    out = []
    for share in SHARES:
        for (model, cam, size, est), rs in imgs.items():
            for p in ca.PRESET_NAMES:
                trio = [rs.get(f"{p} L{n}") for n in (1, 2, "auto")]
                if None in trio or trio[2]["layer_share"] is None:
                    continue
                one, two, auto = trio
                pick = two if auto["layer_share"] >= share else one
                out.append(
                    dict(
                        share=share,
                        model=model,
                        kind=auto["kind"],
                        camera=cam,
                        size=size,
                        estimator=est,
                        preset=p,
                        excess=pick["mae"] - min(one["mae"], two["mae"]),
                    )  # fmt: skip
                )
    summary = []
    for share in SHARES:
        for est in ca.ESTIMATORS:
            sel = [x for x in out if x["share"] == share and x["estimator"] == est]
            if sel:
                ex = np.array([x["excess"] for x in sel])
                summary.append(
                    dict(
                        share=share,
                        estimator=est,
                        cases=len(sel),
                        mean_excess=float(ex.mean()),
                        max_excess=float(ex.max()),
                        over_0001=int((ex > 0.001).sum()),
                    )  # fmt: skip
                )
    return summary


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--size", default="256")
    ap.add_argument("--out", default=str(HERE / "layer2_study.json"))
    ap.add_argument("--parts", default="diagnosis,thickness,probe")
    args = ap.parse_args(argv)
    os.environ.setdefault("XDG_RUNTIME_DIR", "/tmp")
    plan = next(p for p in ca.PLAN if p[0] == args.size)
    doc = ca.load_corpus()
    parts = args.parts.split(",")
    out = json.loads(Path(args.out).read_text()) if Path(args.out).is_file() else {}
    out["size"] = args.size
    save = lambda: Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    if {"diagnosis", "thickness", "facing"} & set(parts):
        from hbao_wgpu.gpu import Renderer

        r = Renderer()
        for part, fn in (("facing", facing), ("diagnosis", diagnosis), ("thickness", thickness)):
            if part in parts:
                out[part] = fn(r, doc, plan)
                save()
    if "probe" in parts:
        results = json.loads(ca.RESULTS.read_text())
        out["probe"] = {sp: probe(results, sp) for sp in ("tuning", "heldout")}
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
