"""What the guard band (Settings.guard_band) buys: AO error along the image borders and
overall, against ray-traced truth, and what it costs in time.

    python benchmarks/guard_band.py            # 256 x 256, 512-sample truth, ~6 min on lavapipe (2 cores)
    python benchmarks/guard_band.py --quick    # 64 x 64, 64-sample truth, to a temporary folder

Scenes: the accuracy benchmark's (validation/scenes.py accuracy_scenes: demo,
sphere_on_floor, corner, city) and the groove (validation/closed_form.groove, R = 1),
whose occluders run along the groove off the image.  Per scene and estimator ('hbao'
scored against the ray tracer's 'uniform' estimand with W(t) = 1 - t^2/R^2, 'gtao'
against 'cosine' with a hard radius, as benchmarks/accuracy_vs_time.py scores them)
and setting (each --presets preset, bias 0, the scene's radius), every guard band of
--bands is rendered; the renders are timed interleaved (every round renders every band
once, so the load of a shared machine spreads over all of them), medians of the whole
call's wall time (AOResult.wall_ms).  Errors of the final AO over the pixels the ray
tracer hits: mean |e| and bias over the whole image and over the border strip (the
outer --border pixels, default size / 16) and over the interior.

Outputs: benchmarks/results/guard_band.json for the default run; --quick, or any
other --size / --truth-samples, writes into a temporary folder (or --out).  The record
holds the command, the commit, the adapter and the load average.
"""

from __future__ import annotations

import argparse

import _bench  # benchmarks/_bench.py: benchmarks/ is on sys.path when this runs as a script
import numpy as np

from hbao_wgpu import Settings
from hbao_wgpu.gpu import Renderer
from hbao_wgpu.validation import closed_form as cf
from hbao_wgpu.validation.raytrace import RayScene, trace_ao
from hbao_wgpu.validation.scenes import accuracy_scenes

ESTIMATORS = {"hbao": ("uniform", True), "gtao": ("cosine", False)}
FULL = dict(size=256, truth_samples=512, reps=3)
QUICK = dict(size=64, truth_samples=64, reps=1)


def scenes(size: int) -> dict:
    """name -> (mesh, camera, AO radius): the accuracy benchmark's scenes and the groove."""
    out = accuracy_scenes(size)
    g = cf.groove(size=size)
    out["groove"] = (g.mesh, g.camera, 1.0)
    return out


def border_mask(shape, border: int) -> np.ndarray:
    """True on the outer `border` pixels of an image of `shape`."""
    m = np.ones(shape, bool)
    m[border:-border, border:-border] = False
    return m


def errors(ao, truth, hit, border: int) -> dict:
    """Mean |e| and mean e (bias) of ao - truth over the hit pixels, whole image, border strip, interior."""
    e = ao.astype(np.float64) - truth
    strip = border_mask(ao.shape, border)
    out = {}
    for name, sel in (("all", hit), ("border", hit & strip), ("interior", hit & ~strip)):
        out[f"mae_{name}"] = float(np.abs(e[sel]).mean()) if sel.any() else float("nan")
        out[f"bias_{name}"] = float(e[sel].mean()) if sel.any() else float("nan")
    return out


def measure_scene(r, name, mesh, cam, R, args, border) -> list[dict]:
    rows = []
    rs = RayScene(mesh)
    for est, (estimand, att) in ESTIMATORS.items():
        truth = trace_ao(rs, cam, R, samples=args.truth_samples, estimand=estimand, attenuation=att, seed=1)
        for preset in args.presets.split(","):
            base = Settings.preset(preset, radius=R, bias_deg=0.0, estimator=est, attenuation=att)
            runs = {g: base.replace(guard_band=g) for g in args.bands}
            results = {g: r.render(mesh, cam, s) for g, s in runs.items()}  # warm-up: pipelines, textures
            times: dict = {g: [] for g in runs}
            for _ in range(args.reps):
                for g, s in runs.items():
                    results[g] = r.render(mesh, cam, s)
                    times[g].append(results[g].wall_ms)
            for g, res in results.items():
                row = dict(scene=name, estimator=est, preset=preset, guard_band=g, radius=R, guard_px=res.guard_px)
                row.update(padded=cam.width + 2 * res.guard_px, wall_ms=_bench.stats(times[g]))
                row.update(errors(res.ao, truth["ao"], truth["hit"], border))
                rows.append(row)
                print(
                    f"{name:16s} {est} {preset:6s} band {g:<4g} margin {res.guard_px:4d} px  "
                    f"mae all {row['mae_all']:.4f} border {row['mae_border']:.4f} "
                    f"(bias {row['bias_border']:+.4f}) interior {row['mae_interior']:.4f}  "
                    f"{row['wall_ms']['median']:.1f} ms",
                    flush=True,
                )
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="64 x 64, 64-sample truth, one round, to a temporary folder")
    ap.add_argument("--size", type=int, default=None, help=f"image side (default {FULL['size']})")
    ap.add_argument(
        "--truth-samples", type=int, default=None, help=f"ray-traced samples (default {FULL['truth_samples']})"
    )
    ap.add_argument("--reps", type=int, default=None, help=f"timed rounds (default {FULL['reps']})")
    ap.add_argument("--bands", type=float, nargs="+", default=[0.0, 0.5, 1.0], help="guard_band values")
    ap.add_argument("--presets", default="high", help="comma-separated presets (default high)")
    ap.add_argument("--scenes", default=None, help="comma-separated scene names (default all)")
    ap.add_argument("--border", type=int, default=None, help="border strip, pixels (default size / 16)")
    ap.add_argument("--out", default=None, help="JSON path")
    args = ap.parse_args(argv)
    plan = QUICK if args.quick else FULL
    committed = (
        not args.quick and args.size in (None, FULL["size"]) and args.truth_samples in (None, FULL["truth_samples"])
    )
    args.size, args.truth_samples = args.size or plan["size"], args.truth_samples or plan["truth_samples"]
    args.reps = args.reps or plan["reps"]
    border = args.border or max(2, args.size // 16)
    r = Renderer()
    record = _bench.run_record("guard_band.py", argv, r)
    all_scenes = scenes(args.size)
    names = args.scenes.split(",") if args.scenes else list(all_scenes)
    rows = []
    for name in names:
        rows += measure_scene(r, name, *all_scenes[name], args, border)
    doc = {**record, "size": args.size, "truth_samples": args.truth_samples, "border_px": border, "results": rows}
    _bench.write_json(_bench.out_path(args.out, not committed, "guard_band.json"), doc)


if __name__ == "__main__":
    main()
