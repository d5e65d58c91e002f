"""The twin of the passes after the march: the separable blur (gpu/passes/blur.py
BlurPass, wgsl/blur.wgsl) and the upsample to full resolution (gpu/passes/upsample.py
UpsamplePass, wgsl/upsample.wgsl).
"""

from __future__ import annotations

import numpy as np

from ...params import blur_plan, resolution_factor
from ...settings import Settings
from .base import f32, for_image, view_pos
from .depth import at_ao_resolution, linearize_depth


# ----------------------------------------------------------------- blur.wgsl
def blur_axis(
    ao: np.ndarray, zbuf: np.ndarray, half_w, axis: int, bilateral: bool = False, sharpness=0.0
) -> np.ndarray:
    """One blur dispatch (wgsl/blur.wgsl) along axis 0 = x or 1 = y, over the linearised
    depth `zbuf` (:func:`linearize_depth`; z == 0 is background, left at 1 and never
    averaged in).  Weights: half_w[|i|] for offset i, times exp(-(dz * sharpness)^2)
    with `bilateral` (dz: the view-z difference to the centre)."""
    # Sums in float64 where the shader sums in f32: only the order and rounding of the
    # additions differ (measured < 2e-7), and the twin stays simple.
    half_w = np.asarray(half_w, np.float32)
    h, w = ao.shape
    bg = zbuf == 0
    r = len(half_w) - 1
    acc = np.zeros((h, w), np.float64)
    wsum = np.zeros((h, w), np.float64)
    n = ao.shape[1 - axis]
    for i in range(-r, r + 1):
        # q = px + i along the axis; taps outside the image or on background are dropped
        src = np.arange(n) + i
        ok = (src >= 0) & (src < n)
        srcc = np.clip(src, 0, n - 1)
        if axis == 0:
            vals, zq, okm = ao[:, srcc], zbuf[:, srcc], np.broadcast_to(ok[None, :], (h, w))
        else:
            vals, zq, okm = ao[srcc, :], zbuf[srcc, :], np.broadcast_to(ok[:, None], (h, w))
        wt = np.where(okm & (zq != 0), half_w[abs(i)], 0.0)
        if bilateral:
            dz = ((zq - zbuf) * sharpness).astype(f32)
            with np.errstate(under="ignore", over="ignore"):  # exp(-dz^2) -> 0 across depth edges is intended
                wt = wt * np.exp(-dz * dz)
        with np.errstate(under="ignore"):
            acc += wt * vals
        wsum += wt
    with np.errstate(invalid="ignore", divide="ignore"):
        out = (acc / wsum).astype(f32)
    out[bg] = 1
    return out


def blur(ao: np.ndarray, gbuffer: np.ndarray, p, settings: Settings) -> np.ndarray:
    """All blur dispatches of `settings` (params.blur_plan), in order, at the AO
    resolution, on the depth that :func:`linearize_depth` makes of `gbuffer`."""
    zbuf = linearize_depth(at_ao_resolution(gbuffer, settings), p, settings.depth_encoding)
    for step in blur_plan(settings):
        ao = blur_axis(ao, zbuf, step.weights, step.axis, bilateral=step.bilateral, sharpness=p["sharpness"])
    return ao


# ----------------------------------------------------------------- upsample.wgsl
UPSAMPLE_PLANE = f32(0.05)  # plane-distance width, in AO radii (upsample.wgsl)
UPSAMPLE_FLAT = f32(1.0) / f32(255.0)  # AO spread of a flat block (upsample.wgsl)


def _full_pos(p, iy, ix, z, h, w):
    s = (ix.astype(f32) + f32(0.5)) / f32(w) * f32(2) - f32(1)
    t = f32(1) - (iy.astype(f32) + f32(0.5)) / f32(h) * f32(2)
    return view_pos(p, s, t, z)


def upsample(ao_low: np.ndarray, gbuffer: np.ndarray, p, settings: Settings) -> np.ndarray:
    """Full-resolution AO from AO at the AO resolution (wgsl/upsample.wgsl): the four
    source texels around each pixel, weighted bilinearly, by a Gaussian in their
    distance to the pixel's tangent plane and by normal agreement; the texel nearest
    the plane where every weight vanishes; background 1.  Pixels of a flat block (all
    four corners surface, their AO within UPSAMPLE_FLAT) take the bilinear blend."""
    f = resolution_factor(for_image(settings, gbuffer))
    h, w = gbuffer.shape[:2]
    lh, lw = ao_low.shape
    zf = linearize_depth(gbuffer, p, settings.depth_encoding)
    iy, ix = np.nonzero(zf != 0)
    pp = _full_pos(p, iy, ix, zf[iy, ix], h, w)
    n_p = gbuffer[iy, ix, :3].astype(f32)
    i0y, i0x = iy // f, ix // f
    fy, fx = ((iy - i0y * f) / f32(f)).astype(f32), ((ix - i0x * f) / f32(f)).astype(f32)
    inv_width = f32(1) / (UPSAMPLE_PLANE * p["radius"])
    acc, wsum = np.zeros(len(iy), f32), np.zeros(len(iy), f32)
    best_d, best_ao = np.full(len(iy), np.inf, f32), np.ones(len(iy), f32)
    lin, lo, hi = np.zeros(len(iy), f32), np.full(len(iy), np.inf, f32), np.full(len(iy), -np.inf, f32)
    surface = np.ones(len(iy), bool)
    for oy, ox in ((0, 0), (0, 1), (1, 0), (1, 1)):  # k = 0..3: o = (k & 1, k >> 1)
        qy, qx = np.minimum(i0y + oy, lh - 1), np.minimum(i0x + ox, lw - 1)
        sy, sx = qy * f, qx * f
        zq = zf[sy, sx]
        ok = zq != 0
        aq = ao_low[qy, qx]
        surface &= ok
        lo, hi = np.minimum(lo, aq), np.maximum(hi, aq)
        dplane = np.abs(np.sum(n_p * (_full_pos(p, sy, sx, zq, h, w) - pp), -1, dtype=f32))
        closer = ok & (dplane < best_d)
        best_d, best_ao = np.where(closer, dplane, best_d), np.where(closer, aq, best_ao)
        bx = fx if ox == 1 else f32(1) - fx
        by = fy if oy == 1 else f32(1) - fy
        lin += (bx * by) * aq
        t = (dplane * inv_width).astype(f32)
        c = np.maximum(np.sum(n_p * gbuffer[sy, sx, :3], -1, dtype=f32), f32(0))
        c4 = (c * c) * (c * c)
        with np.errstate(under="ignore", over="ignore"):
            wt = np.where(ok, bx * by * np.exp(-t * t).astype(f32) * c4 * c4, f32(0)).astype(f32)
        acc += wt * aq
        wsum += wt
    out = np.ones((h, w), f32)
    with np.errstate(invalid="ignore", divide="ignore"):
        weighted = np.where(wsum > f32(1e-6), acc / wsum, best_ao)
    out[iy, ix] = np.where(surface & (hi - lo <= UPSAMPLE_FLAT), lin, weighted)
    return out
