"""The GTAO estimator of Jimenez et al. 2016: the HBAO pass with ESTIMATOR = 1, the
cosine-weighted horizon integral per slice (gpu/passes/hbao.py HbaoPass,
wgsl/hbao_gtao.wgsl march_gtao, gtao_slice); with two layers the same integral over
occupied sectors (gtao_sectors).
"""

from __future__ import annotations

import numpy as np

from .base import HALF_PI, f32, is_ortho
from .march import _Pixels, _steps, fma, plane_dir
from .sectors import SECTORS, _line_back, _line_n2, _line_of, layer1_depth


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
    return hc


def gtao_sectors(ctx, px, dir_px, m, cos_n):
    """hbao_gtao.wgsl gtao_sectors (LAYERS = 2): one slice side's visible arc from the
    occupied bins of the sample texels' view-ray segments (sectors.march_sectors' segments),
    the bins uniform in the side's cosine-weighted arc gtao_arc(h, m)."""
    p, c = ctx.p, ctx.c
    top = (m + HALF_PI).astype(f32)
    full = gtao_arc(top, m, cos_n).astype(f32)
    is_open = (top > 0) & (full > 0)
    k = (f32(SECTORS) / np.where(is_open, full, f32(1))).astype(f32)
    low_cos = np.cos(top).astype(f32)
    r2, radius = f32(p["radius"] * p["radius"]), f32(p["radius"])
    mask = np.zeros(len(px.pos), np.uint32)
    occ = np.zeros(len(px.pos), f32)
    for st in _steps(ctx, px, dir_px):
        use = st.use & (st.dist2 > 0)
        corr = np.zeros(len(px.pos), f32)
        if c["SNAP"]:  # the face plane's own cosine off the slice
            tv = plane_dir(px, st.ray, is_ortho(p))
            corr = (
                low_cos
                - np.sum(tv * px.view_dir, -1, dtype=f32)
                / np.sqrt(np.maximum(np.sum(tv * tv, -1, dtype=f32), f32(1e-30)))
            ).astype(f32)
        ln = _line_of(p, st, r2, f32(0))
        front2 = st.z2 < 0
        t2 = (st.z + np.abs(st.z2)).astype(f32)
        depth = layer1_depth(ctx, px, st, t2)
        for start, end, u in ((f32(0), depth, use), (t2, fma(f32(c["DEEP"]), radius, t2), use & front2)):
            bits, w = _gtao_segment(ctx, px, st, ln, start, end, k, m, cos_n, top, corr, u)
            occ = fma(w, np.bitwise_count(bits & ~mask).astype(f32), occ)
            mask = (mask | bits).astype(np.uint32)
    return np.where(is_open, (full * (f32(1) - occ / f32(SECTORS))).astype(f32), f32(0)).astype(f32)


def _gtao_bin(ctx, px, st, ln, t, k, m, cos_n, top, corr):
    """hbao_gtao.wgsl gtao_bin: the bin edge nearest the arc up to the angle of the
    line's point at t (clamped to the tangent), in [0, SECTORS]."""
    back = _line_back(ctx.p, st)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        pt = (st.d + t[:, None] * back).astype(f32) if np.ndim(t) else (st.d + t * back).astype(f32)
        cs = np.sum(pt * px.view_dir, -1, dtype=f32) / np.sqrt(np.maximum(_line_n2(ln, t), f32(1e-30)))
        cs = np.clip((cs + corr).astype(f32), -1, 1)
        g = gtao_arc(np.minimum(np.arccos(cs).astype(f32), top), m, cos_n).astype(f32)
        b = np.clip(np.floor(fma(g, k, f32(0.5))), 0, SECTORS)
    return np.nan_to_num(b).astype(np.uint32)


def _gtao_segment(ctx, px, st, ln, start, end, k, m, cos_n, top, corr, use):
    """hbao_gtao.wgsl gtao_segment: sectors.segment_bins with gtao_bin's bins."""
    t0 = np.maximum((ln.tn - ln.half).astype(f32), start).astype(f32)
    t1 = np.minimum((ln.tn + ln.half).astype(f32), end).astype(f32)
    b0 = _gtao_bin(ctx, px, st, ln, t0, k, m, cos_n, top, corr)
    b1 = _gtao_bin(ctx, px, st, ln, t1, k, m, cos_n, top, corr)
    lo, hi = np.minimum(b0, b1).astype(np.uint64), np.maximum(b0, b1).astype(np.uint64)
    ones = np.uint64(0xFFFFFFFF)
    bits = ((ones >> (np.uint64(SECTORS) - hi)) & (ones << lo)) & ones  # the shader's shifts, hi > lo
    bits = np.where(use & (t1 > t0) & (hi > lo), bits, 0).astype(np.uint32)
    w = np.ones_like(t0)
    if ctx.c["ATTENUATION"]:
        w = (f32(1) - (_line_n2(ln, np.clip(ln.tn, t0, t1).astype(f32)) * ctx.p["inv_r2"]).astype(f32)).astype(f32)
    return bits, w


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
    dv = np.sum(dir3 * view_dir, -1, dtype=f32)
    jac = (view_dir[:, 2] / np.maximum(f32(1) - dv * dv, f32(1e-6))).astype(f32)
    if ctx.zbuf2 is not None:  # LAYERS = 2: the -dir side is the dir side with the normal's angle mirrored
        arcs = gtao_sectors(ctx, px, dir_px, n, cos_n) + gtao_sectors(ctx, px, -dir_px, (-n).astype(f32), cos_n)
        return jac * proj_len * arcs, jac
    hc0 = march_gtao(ctx, px, dir_px, np.cos(n + HALF_PI).astype(f32))
    hc1 = march_gtao(ctx, px, -dir_px, np.cos(n - HALF_PI).astype(f32))
    h1 = n + np.minimum(np.arccos(np.clip(hc0, -1, 1)) - n, HALF_PI)
    h0 = n + np.maximum(-np.arccos(np.clip(hc1, -1, 1)) - n, -HALF_PI)
    return jac * proj_len * (gtao_arc(h0, n, cos_n) + gtao_arc(h1, n, cos_n)), jac
