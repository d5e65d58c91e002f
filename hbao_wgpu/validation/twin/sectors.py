"""The two-layer estimator: the HBAO pass with ESTIMATOR = 0 and LAYERS = 2, occluded
elevation sectors over both depth layers (gpu/passes/hbao.py HbaoPass,
wgsl/hbao_sectors.wgsl march_sectors).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .base import f32, is_ortho
from .march import _steps, dot3, fma, plane_sine, tangent_sines

SECTORS = 32  # hbao.wgsl SECTORS: bins of sin h above the biased tangent


class _Line(NamedTuple):
    """hbao.wgsl struct Line: a sample texel's view ray as the line d + t back."""

    dz: np.ndarray
    a: np.ndarray
    hb2: np.ndarray
    dist2: np.ndarray
    tn: np.ndarray
    half: np.ndarray
    off: np.ndarray


def _line_back(p, st):
    """hbao_sectors.wgsl line_back: the direction a sample's line runs behind its point."""
    return np.broadcast_to(np.array([0, 0, -1], f32), st.ray.shape) if is_ortho(p) else st.ray


def _line_of(p, st, r2, off):
    """hbao.wgsl line_of."""
    back = _line_back(p, st)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        a = dot3(back)
        hb = np.sum(st.d * back, -1, dtype=f32)
        inv_a = (f32(1) / a).astype(f32)
        disc = fma(hb, hb, -(a * (st.dist2 - r2).astype(f32)).astype(f32))
        half = (np.sqrt(np.maximum(disc, f32(0))) * inv_a).astype(f32)
        return _Line(st.d[:, 2], a, np.asarray(hb + hb, f32), st.dist2, np.asarray(-hb * inv_a, f32), half, off)


def _line_n2(ln, t):
    return fma(t, fma(ln.a, t, ln.hb2), ln.dist2)


def _line_bin(ln, t, k):
    """hbao.wgsl line_bin: the bin edge nearest the elevation sine at t, in [0, 32]."""
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        s = ((ln.dz - t).astype(f32) * (f32(1) / np.sqrt(np.maximum(_line_n2(ln, t), f32(1e-30))))).astype(f32)
        b = np.clip(np.floor(fma(s, k, ln.off)), 0, SECTORS)
    return np.nan_to_num(b).astype(np.uint32)


def segment_bins(ctx, ln, start, end, k, use):
    """hbao.wgsl segment_bins: (the bins covered by the line's part from t = start to
    end within R; W(r) at its point nearest the pixel's)."""
    t0 = np.maximum((ln.tn - ln.half).astype(f32), start).astype(f32)
    t1 = np.minimum((ln.tn + ln.half).astype(f32), end).astype(f32)
    b0, b1 = _line_bin(ln, t0, k), _line_bin(ln, t1, k)
    lo, hi = np.minimum(b0, b1).astype(np.uint64), np.maximum(b0, b1).astype(np.uint64)
    ones = np.uint64(0xFFFFFFFF)
    bits = ((ones >> (np.uint64(SECTORS) - hi)) & (ones << lo)) & ones  # the shader's shifts, hi > lo
    bits = np.where(use & (t1 > t0) & (hi > lo), bits, 0).astype(np.uint32)
    w = np.ones_like(t0)
    if ctx.c["ATTENUATION"]:
        w = (f32(1) - (_line_n2(ln, np.clip(ln.tn, t0, t1).astype(f32)) * ctx.p["inv_r2"]).astype(f32)).astype(f32)
    return bits, w


def layer1_depth(ctx, px, st, t2):
    """hbao_sectors.wgsl layer1_depth: the t to which layer 1's object reaches behind a
    sample's point: layer 2 where it is the back face, else THIN R before a front face or
    LONE R with nothing behind, at least STEP_DEEP march steps at the sample's depth."""
    p, c = ctx.p, ctx.c
    radius = f32(p["radius"])
    depth_scale = np.ones_like(st.z) if is_ortho(p) else -st.z
    step_view = ((px.step_px * f32(abs(p["ray_kx"]))).astype(f32) * depth_scale).astype(f32)
    thick = np.where(st.z2 < 0, f32(c["THIN"]), f32(c["LONE"])).astype(f32)
    guess = np.maximum((thick * radius).astype(f32), (f32(c["STEP_DEEP"]) * step_view).astype(f32))
    return np.where(st.z2 > 0, t2, guess).astype(f32)


FAR_T = f32(3.0e38)  # hbao_sectors.wgsl FAR_T: t beyond every segment's end


def above_plane(p, px, st):
    """hbao_sectors.wgsl above_plane: (lo, hi), the span of t over which a sample's line
    lies above the pixel's face plane."""
    nd = np.sum(px.nrm * st.d, -1, dtype=f32)
    nb = np.sum(px.nrm * _line_back(p, st), -1, dtype=f32)
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        tp = (-nd / np.where(nb == 0, f32(1), nb)).astype(f32)
    lo = np.where(nb > 0, tp, np.where(nd < 0, FAR_T, f32(0))).astype(f32)
    return lo, np.where(nb < 0, tp, FAR_T).astype(f32)


def march_sectors(ctx, px, dir_px):
    """hbao.wgsl march_sectors: HBAO over two layers as a mask of SECTORS bins of sin h,
    each bin weighted by W(r) of the first sample to cover it."""
    p, c = ctx.p, ctx.c
    sin_h0, sin_t = tangent_sines(p, px, dir_px)
    is_open = sin_h0 < 1
    k = (f32(SECTORS) / np.where(is_open, (f32(1) - sin_h0).astype(f32), f32(1))).astype(f32)
    off0 = fma(-sin_h0, k, f32(0.5))
    if c["SNAP"]:
        off0 = fma(sin_t, k, off0)
    r2, radius = f32(p["radius"] * p["radius"]), f32(p["radius"])
    mask = np.zeros(len(px.pos), np.uint32)
    ao = np.zeros(len(px.pos), f32)
    for st in _steps(ctx, px, dir_px):
        use = st.use & (st.dist2 > 0)
        ln = _line_of(p, st, r2, fma(-plane_sine(p, c, px, st.ray), k, off0))
        front2 = st.z2 < 0
        t2 = (st.z + np.abs(st.z2)).astype(f32)
        lo, hi = above_plane(p, px, st)
        end1 = np.minimum(layer1_depth(ctx, px, st, t2), hi)
        end2 = np.minimum(fma(f32(c["DEEP"]), radius, t2), hi)
        for bits, w in (
            segment_bins(ctx, ln, np.maximum(lo, f32(0)), end1, k, use),
            segment_bins(ctx, ln, np.maximum(lo, t2), end2, k, use & front2),
        ):
            ao = fma(w, np.bitwise_count(bits & ~mask).astype(f32), ao)
            mask = (mask | bits).astype(np.uint32)
    return np.where(is_open, (ao * (f32(1) - sin_h0)).astype(f32) / f32(SECTORS), f32(0)).astype(f32)
