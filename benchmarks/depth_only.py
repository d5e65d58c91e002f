"""AO from depth alone against AO from the true normals and against ray-traced truth.

On the accuracy benchmark's scenes (hbao_wgpu.validation.scenes.accuracy_scenes),
per estimator ('hbao' against the uniform estimand with W(r), 'gtao' against the
cosine one with a hard radius, as benchmarks/accuracy_vs_time.py scores them, bias
0): the renderer's own G-buffer gives AO from its true (face) normals; the same
depth with the normals left out (ao_from_gbuffer(None, depth, camera): the normals
pass derives them) gives AO from depth alone.  Reported per scene: mean and max
|depth-only - normals| over the hit pixels and away from silhouettes (3 px from
background or a > 5 % depth jump), the mean angle between the derived and the true
normals, and each one's mean |error| against the ray-traced truth.

  PYTHONPATH=. python benchmarks/depth_only.py              # 192 px, 256 truth samples
  PYTHONPATH=. python benchmarks/depth_only.py --quick      # 96 px, 64 samples, temp folder

The full run writes benchmarks/results/depth_only.json (--out PATH elsewhere).
"""

from __future__ import annotations

import argparse

import numpy as np
from _bench import out_path, run_record, write_json
from scipy import ndimage
from tqdm import tqdm

import hbao_wgpu as hb
from hbao_wgpu.gpu import default_renderer
from hbao_wgpu.validation.raytrace import RayScene, trace_ao
from hbao_wgpu.validation.scenes import accuracy_scenes

ESTIMATORS = {"hbao": ("uniform", True), "gtao": ("cosine", False)}
FULL_RUN = dict(size=192, truth_samples=256)
QUICK_RUN = dict(size=96, truth_samples=64)
BAND_PX = 3  # "away from silhouettes": farther than this from background or a depth jump
JUMP = 0.05  # a depth jump: neighbours' view depths differ by more than this fraction


def silhouette_band(hit: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """Pixels within BAND_PX of background or of a depth jump between neighbours."""
    jump = np.zeros_like(hit)
    with np.errstate(invalid="ignore"):
        jump[:, 1:] |= np.abs(np.diff(depth, axis=1)) > JUMP * depth[:, 1:]
        jump[1:, :] |= np.abs(np.diff(depth, axis=0)) > JUMP * depth[1:, :]
    return ndimage.binary_dilation(~hit | jump, iterations=BAND_PX)


def score(renderer, mesh, cam, settings, truth) -> dict:
    """One scene and estimator: the comparisons above, as a dict of floats."""
    res = renderer.render(mesh, cam, settings, intermediates=True)
    g = res.gbuffer
    hit = np.sum(g[..., :3] ** 2, -1) > 0.25
    depth = np.where(hit, g[..., 3], np.nan)
    dep = renderer.render_gbuffer_input(None, depth, cam, settings, intermediates=True)
    view_depth = np.where(hit, _view_depth(g, cam), np.nan)
    away = hit & ~silhouette_band(hit, view_depth)
    d = np.abs(dep.ao.astype(np.float64) - res.ao)
    cos = np.clip(np.sum(dep.gbuffer[..., :3] * g[..., :3], -1), -1.0, 1.0)
    return {
        "hit_pixels": int(hit.sum()),
        "away_pixels": int(away.sum()),
        "depth_only_vs_normals_mean": float(d[hit].mean()),
        "depth_only_vs_normals_max": float(d[hit].max()),
        "depth_only_vs_normals_mean_away": float(d[away].mean()),
        "depth_only_vs_normals_max_away": float(d[away].max()),
        "normal_angle_mean_deg": float(np.degrees(np.arccos(cos[hit])).mean()),
        "normal_angle_mean_deg_away": float(np.degrees(np.arccos(cos[away])).mean()),
        "normals_vs_truth_mae": float(np.abs(res.ao.astype(np.float64) - truth)[hit].mean()),
        "depth_only_vs_truth_mae": float(np.abs(dep.ao.astype(np.float64) - truth)[hit].mean()),
    }


def _view_depth(g, cam) -> np.ndarray:
    from hbao_wgpu.camera import Projection
    from hbao_wgpu.gbuffer import view_z

    return -view_z(g[..., 3].astype(np.float64), Projection.from_camera(cam), "ogl")


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="96 px, 64 truth samples, results to a temp folder")
    ap.add_argument("--size", type=int, default=None, help="image side, pixels (default 192; quick 96)")
    ap.add_argument("--truth-samples", type=int, default=None, help="ray-traced samples a pixel (default 256)")
    ap.add_argument("--out", default=None, help="JSON path (default benchmarks/results/depth_only.json)")
    args = ap.parse_args(argv)
    base = QUICK_RUN if args.quick else FULL_RUN
    size, n_truth = args.size or base["size"], args.truth_samples or base["truth_samples"]
    full = not args.quick and args.size is None and args.truth_samples is None
    path = out_path(args.out, not full and args.out is None, "depth_only.json")
    renderer = default_renderer()
    rows = []
    scenes = accuracy_scenes(size)
    for name, (mesh, cam, R) in tqdm(scenes.items(), desc="depth only"):
        rs = RayScene(mesh)
        for est, (estimand, att) in ESTIMATORS.items():
            truth = trace_ao(rs, cam, R, samples=n_truth, estimand=estimand, attenuation=att, seed=1)["ao"]
            s = hb.Settings(radius=R, bias_deg=0.0, estimator=est, attenuation=att)
            rows.append({"scene": name, "estimator": est, "radius": R, **score(renderer, mesh, cam, s, truth)})
    doc = {"run": run_record("depth_only.py", argv, renderer), "size": size, "truth_samples": n_truth, "rows": rows}
    write_json(path, doc)
    for r in rows:
        print(
            f"{r['scene']:16s} {r['estimator']}: |depth-only - normals| mean {r['depth_only_vs_normals_mean']:.4f} "
            f"(away {r['depth_only_vs_normals_mean_away']:.5f}, max away {r['depth_only_vs_normals_max_away']:.3f}); "
            f"vs truth {r['normals_vs_truth_mae']:.4f} -> {r['depth_only_vs_truth_mae']:.4f}; "
            f"normal angle {r['normal_angle_mean_deg']:.2f} deg"
        )
    return doc


if __name__ == "__main__":
    main()
