"""The GTAO estimator of Jimenez et al. 2016: the HBAO pass with ESTIMATOR = 1, the
cosine-weighted horizon integral per slice (gpu/passes/hbao.py HbaoPass,
wgsl/hbao_gtao.wgsl march_gtao, gtao_slice).
"""

from __future__ import annotations

import numpy as np

from .base import HALF_PI, f32, is_ortho
from .march import _Pixels, _steps, plane_dir


def march_gtao(ctx, px, dir_px, low_cos):
    """hbao.wgsl march_gtao: the largest (falloff-blended) horizon cosine along one direction.

    What it estimates (docs/validation.md, "What GTAO with attenuation estimates"):
    cosine AO with a hard radius without attenuation; with it, the ray tracer's
    'cosine_curved', cosine AO along rays that bend towards the eye as W falls
    (a direction with cosine u to the view is occluded iff some sample has
    ``low + W(r) (cos - low) > u``); on every scene measured more open than cosine AO
    with W."""
    hc = low_cos.copy()
    for st in _steps(ctx, px, dir_px):
        use = st.use & (st.dist2 > 0)
        hc = np.where(use, np.maximum(hc, _gtao_candidate(ctx, px, st.ray, st.d, st.dist2, low_cos)), hc).astype(f32)
        if st.use2 is not None:  # layer 2's candidate, blended by its own falloff
            use2 = use & st.use2 & (st.dist2_2 > 0)
            mixed = _gtao_candidate(ctx, px, st.ray, st.d2, st.dist2_2, low_cos)
            hc = np.where(use2, np.maximum(hc, mixed), hc).astype(f32)
    return hc


def _gtao_candidate(ctx, px, ray, d, dist2, low_cos):
    """march_gtao's horizon cosine of one sample point, blended towards low_cos by its
    falloff: a blend in cosine space, not a weight on the occlusion."""
    p, c, view_dir = ctx.p, ctx.c, px.view_dir
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        if c["ATTENUATION"]:
            w = np.maximum(f32(1) - dist2 * p["inv_r2"], f32(0))
        else:
            w = np.where(dist2 * p["inv_r2"] < 1, f32(1), f32(0))
        cos_s = np.sum(d * view_dir, axis=-1, dtype=f32) / np.sqrt(dist2)
        if c["SNAP"]:  # the face plane's own cosine off the slice
            tv = plane_dir(px, ray, is_ortho(p))
            cos_s = cos_s + (
                low_cos
                - np.sum(tv * view_dir, -1, dtype=f32) / np.sqrt(np.maximum(np.sum(tv * tv, -1, dtype=f32), f32(1e-30)))
            )
        return (low_cos + (cos_s - low_cos) * w).astype(f32)


def gtao_arc(h, n, cos_n):
    return (cos_n + f32(2) * h * np.sin(n) - np.cos(f32(2) * h - n)) * f32(0.25)


def gtao_slice(ctx, px: _Pixels, dir_px):
    """hbao.wgsl, the GTAO branch of one slice (dir_px and -dir_px): (the slice's
    cosine-weighted visible arc times the projected normal's length and the
    slice's Jacobian, that Jacobian)."""
    pos, nrm, view_dir = px.pos, px.nrm, px.view_dir
    a = ctx.p["px_aspect"]  # exactly 1 for square pixels: dir3 stays unit, as in the shader
    dir3 = np.stack([dir_px[:, 0], -dir_px[:, 1] * a, np.zeros(len(pos), f32)], axis=-1).astype(f32)
    if a != 1:
        dir3 = (dir3 / np.linalg.norm(dir3, axis=-1, keepdims=True)).astype(f32)
    ortho = dir3 - np.sum(dir3 * view_dir, -1, keepdims=True) * view_dir
    axis = np.cross(ortho, view_dir)
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    proj_n = nrm - axis * np.sum(nrm * axis, -1, keepdims=True)
    proj_len = np.linalg.norm(proj_n, axis=-1).astype(f32)
    cos_n = np.clip(np.sum(proj_n * view_dir, -1) / np.maximum(proj_len, f32(1e-20)), -1, 1).astype(f32)
    n = (np.where(np.sum(ortho * proj_n, -1) >= 0, f32(1), f32(-1)) * np.arccos(cos_n)).astype(f32)
    hc0 = march_gtao(ctx, px, dir_px, np.cos(n + HALF_PI).astype(f32))
    hc1 = march_gtao(ctx, px, -dir_px, np.cos(n - HALF_PI).astype(f32))
    h1 = n + np.minimum(np.arccos(np.clip(hc0, -1, 1)) - n, HALF_PI)
    h0 = n + np.maximum(-np.arccos(np.clip(hc1, -1, 1)) - n, -HALF_PI)
    dv = np.sum(dir3 * view_dir, -1, dtype=f32)
    jac = (view_dir[:, 2] / np.maximum(f32(1) - dv * dv, f32(1e-6))).astype(f32)
    return jac * proj_len * (gtao_arc(h0, n, cos_n) + gtao_arc(h1, n, cos_n)), jac
