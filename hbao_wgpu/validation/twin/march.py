"""The HBAO pass's march set-up, shared by its three estimators (gpu/passes/hbao.py
HbaoPass; wgsl/hbao.wgsl up to the direction loop, wgsl/march.wgsl, and the samples of
wgsl/hbao_horizon.wgsl sample_at): the pixels that march, the view rays and points,
the face plane, the biased tangent, and the step loop every estimator reads.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ...params import DEPTH_MIP_LEVELS
from .base import f32, is_background, is_ortho
from .depth import sample_texel


def fma(a, b, c):
    """WGSL fma(a, b, c) as lavapipe computes it: the product rounded to float32, then
    the sum (tests/gpu/test_march.py::test_fma_rounding_is_the_twins checks it).  A
    GPU that fuses rounds once and differs in the last bit, well within TOL."""
    return (np.asarray(a, f32) * np.asarray(b, f32)).astype(f32) + np.asarray(c, f32)


def dot3(v):
    """hbao.wgsl dot3: |v|^2 of (..., 3) vectors as fma(x, x, fma(y, y, z * z))."""
    return fma(v[..., 0], v[..., 0], fma(v[..., 1], v[..., 1], (v[..., 2] * v[..., 2]).astype(f32)))


def ray_at(p, qx, qy) -> np.ndarray:
    """hbao.wgsl ray_at: the view ray (z = -1) through AO-texel coordinates q (orthographic:
    x, y are the ray's origin)."""
    return np.stack([fma(qx, p["ray_kx"], p["ray_cx"]), fma(qy, p["ray_ky"], p["ray_cy"]), -np.ones_like(qx)], -1)


def texel_ray(p, tx, ty) -> np.ndarray:
    """hbao.wgsl texel_ray: ray_at at the centres of texels (tx, ty), one fma per axis
    from ray_at's at texel 0's centre."""
    r0x, r0y = fma(f32(0.5), p["ray_kx"], p["ray_cx"]), fma(f32(0.5), p["ray_ky"], p["ray_cy"])
    tx, ty = np.asarray(tx, f32), np.asarray(ty, f32)
    return np.stack([fma(tx, p["ray_kx"], r0x), fma(ty, p["ray_ky"], r0y), -np.ones_like(tx)], -1)


K0_MIN = f32(1e-6)  # hbao.wgsl K0_MIN


def point_on(p, ray, z) -> np.ndarray:
    """hbao.wgsl point_on: the point at view z (..., ) on the rays (..., 3)."""
    if is_ortho(p):
        return np.concatenate([ray[..., :2], np.asarray(z, f32)[..., None]], -1).astype(f32)
    return (ray * -np.asarray(z, f32)[..., None]).astype(f32)


def _fetch_sample(zbuf, p, qx, qy, snap, mips=None, center=None):
    """hbao.wgsl sample_at: (ray through the (snapped) sample point, its view
    z, inside, valid) at float pixel coords (qx, qy); z == 0 (background) is not valid.
    With the view-z MIP chain `mips` (Settings.depth_mips) the depth and the snapped
    point are the level's texel (sample_texel) for a pixel centred at `center`."""
    h, w = zbuf.shape
    tx, ty = np.floor(qx), np.floor(qy)
    inside = (tx >= 0) & (ty >= 0) & (tx < p["width"]) & (ty < p["height"])
    if mips is None:
        z = zbuf[np.clip(ty, 0, h - 1).astype(np.int64), np.clip(tx, 0, w - 1).astype(np.int64)]
    else:
        iy, ix, lvl = sample_texel(qx - center[:, 0], qy - center[:, 1], tx, ty, h, w)
        z = np.zeros(len(ix), f32)
        for m in range(DEPTH_MIP_LEVELS + 1):
            at = lvl == m
            z[at] = mips[m][iy[at] >> m, ix[at] >> m]
        tx, ty = ix.astype(f32), iy.astype(f32)
    ray = texel_ray(p, tx, ty) if snap else ray_at(p, qx.astype(f32), qy.astype(f32))
    return ray, z, inside, inside & (z != 0)


def plane_dir(px, ray, ortho=False):
    """hbao.wgsl plane_dir: from the pixel's point towards the face plane's point on `ray`."""
    if ortho:
        o = np.concatenate([ray[:, :2], np.zeros((len(ray), 1), f32)], -1)
        d = np.broadcast_to(np.array([0, 0, -1], f32), ray.shape)
        k = -px.nrm[:, 2]
        off = px.npos - np.sum(px.nrm * o, -1, dtype=f32)
        return np.where((k < 0)[:, None], (px.pos - o) * k[:, None] - d * off[:, None], d).astype(f32)
    kappa = np.maximum(fma(px.nk[:, 0], ray[:, 0], fma(px.nk[:, 1], ray[:, 1], -px.nk[:, 2])), f32(0))  # ray z = -1
    return fma(-kappa[:, None], px.ray, ray).astype(f32)


def sin_elevation(t):
    return (t[:, 2] * (f32(1) / np.sqrt(np.maximum(dot3(t), f32(1e-30))))).astype(f32)


def plane_sine(p, c, px, ray):
    """hbao.wgsl plane_sine: sin of the face plane's elevation along `ray` (SNAP), else 0."""
    return sin_elevation(plane_dir(px, ray, is_ortho(p))) if c["SNAP"] else np.zeros(len(ray), f32)


def tangent_sines(p, px, dir_px):
    """hbao.wgsl tangent_sines: (sin of the biased start horizon, sin of the tangent)."""
    t = plane_dir(px, ray_at(p, px.center[:, 0] + dir_px[:, 0], px.center[:, 1] + dir_px[:, 1]), is_ortho(p))
    len2 = np.sum(t * t, -1, dtype=f32)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = (f32(1) / np.sqrt(len2)).astype(f32)
        sin_t = np.where(len2 > 0, t[:, 2] * inv, f32(0)).astype(f32)
        cos_t = np.where(len2 > 0, np.sqrt(t[:, 0] * t[:, 0] + t[:, 1] * t[:, 1]) * inv, f32(1)).astype(f32)
    sin_h = (sin_t * p["cos_bias"] + cos_t * p["sin_bias"]).astype(f32)
    sin_h = np.where(cos_t * p["cos_bias"] - sin_t * p["sin_bias"] <= 0, f32(1), sin_h).astype(f32)
    return sin_h, sin_t


class _Ctx:
    """What every march reads (the shader's bindings and override constants); zbuf2 is
    layer 2's view z (LAYERS = 2) or None; mips the view-z MIP chain (DEPTH_MIPS) or None."""

    def __init__(self, zbuf, p, c, zbuf2=None, mips=None):
        self.zbuf, self.p, self.c, self.zbuf2, self.mips = zbuf, p, c, zbuf2, mips


class _Step(NamedTuple):
    """One march step for every pixel (hbao.wgsl struct Step)."""

    use: np.ndarray  # inside, not background, before the first exit
    ray: np.ndarray
    d: np.ndarray
    dist2: np.ndarray
    use2: np.ndarray | None = None  # LAYERS = 2: a layer-2 point under the texel
    d2: np.ndarray | None = None
    dist2_2: np.ndarray | None = None
    z: np.ndarray | None = None  # LAYERS = 2: layer 1's view z, layer 2's as stored (sign: facing)
    z2: np.ndarray | None = None


def _offset(p, ray, z, pos):
    with np.errstate(invalid="ignore", over="ignore"):
        d = (point_on(p, ray, z) - pos).astype(f32)
        return d, dot3(d)


def _steps(ctx, px, dir_px):
    """The march loop shared by both estimators (hbao.wgsl march.wgsl march_point / in_image, sample_at): yields a _Step
    per step, with the layer-2 point of the same texel when ctx.zbuf2 is given."""
    alive = np.ones(len(px.pos), bool)
    h, w = ctx.zbuf.shape
    for i in range(ctx.c["STEPS"]):
        live = alive & (i < px.n_steps)
        tpx = (f32(i) + px.jit) * px.step_px
        qx = px.center[:, 0] + dir_px[:, 0] * tpx
        qy = px.center[:, 1] + dir_px[:, 1] * tpx
        ray, z, inside, valid = _fetch_sample(ctx.zbuf, ctx.p, qx, qy, ctx.c["SNAP"], ctx.mips, px.center)
        alive &= ~(live & ~inside)  # leaving the image ends the march
        d, dist2 = _offset(ctx.p, ray, z, px.pos)
        if ctx.zbuf2 is None:
            yield _Step(live & valid, ray, d, dist2)
            continue
        ty, tx = np.clip(np.floor(qy), 0, h - 1).astype(np.int64), np.clip(np.floor(qx), 0, w - 1).astype(np.int64)
        if ctx.mips is not None:  # layer 2 under the level's texel, where layer 1's depth was read
            ty, tx, _ = sample_texel(qx - px.center[:, 0], qy - px.center[:, 1], np.floor(qx), np.floor(qy), h, w)
        z2 = ctx.zbuf2[ty, tx]
        d2, dist2_2 = _offset(ctx.p, ray, -np.abs(z2), px.pos)  # > 0 stored: a back face
        yield _Step(live & valid, ray, d, dist2, live & valid & (z2 != 0), d2, dist2_2, z, z2)


class _Pixels(NamedTuple):
    """The pixels that march (hbao.wgsl main up to the direction loop), one row each."""

    iy: np.ndarray
    ix: np.ndarray
    pos: np.ndarray  # view position
    nrm: np.ndarray
    npos: np.ndarray  # dot(nrm, pos)
    ray: np.ndarray  # texel_ray of the pixel's own texel
    nk: np.ndarray  # nrm / dot(nrm, ray), that at most -K0_MIN (hbao.wgsl main)
    center: np.ndarray  # pixel coords of the texel centre
    view_dir: np.ndarray
    step_px: np.ndarray
    jit: np.ndarray
    n_steps: np.ndarray
    rot: np.ndarray


def marching_pixels(gbuffer, zbuf, noise, p, c) -> _Pixels:
    """Non-background pixels whose projected radius is at least one pixel, with their
    step, jitter and rotation (hbao.wgsl main: background and normal from the G-buffer,
    z from the linearised depth)."""
    iy, ix = np.nonzero(~is_background(gbuffer))
    center = np.stack([ix.astype(f32) + f32(0.5), iy.astype(f32) + f32(0.5)], axis=-1)
    ray = texel_ray(p, ix, iy)
    pos = point_on(p, ray, zbuf[iy, ix])
    nrm = gbuffer[iy, ix, :3].astype(f32)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        r_proj = p["radius"] * p["proj_scale"] / -pos[:, 2]  # orthographic: R / pixel size at any depth
        if is_ortho(p):
            r_proj = np.full(len(pos), p["radius"] * p["proj_scale"], f32)
        r_px = np.minimum(r_proj, p["max_radius_px"]).astype(f32)
    diag = np.sqrt(p["width"] * p["width"] + p["height"] * p["height"], dtype=f32)  # length(vec2(w, h))
    r_px = np.minimum(r_px, diag).astype(f32)
    act = r_px >= 1  # early-out below one pixel (NaN fails too)
    iy, ix, pos, nrm, r_px, center, ray = iy[act], ix[act], pos[act], nrm[act], r_px[act], center[act], ray[act]
    n_steps = np.minimum(c["STEPS"], r_px.astype(np.int64))
    step_px = (r_px / n_steps.astype(f32)).astype(f32)
    nz = noise[iy % c["NOISE_SIZE"], ix % c["NOISE_SIZE"]]
    rot = nz[:, 0].astype(f32) if c["ROTATE"] else np.zeros(len(iy), f32)
    jit = (f32(0.1) + f32(0.9) * nz[:, 1]).astype(f32) if c["JITTER"] else np.ones(len(iy), f32)
    view_dir = -pos / np.linalg.norm(pos, axis=-1, keepdims=True).astype(f32)
    if is_ortho(p):  # parallel rays: every point sees the eye along +z
        view_dir = np.broadcast_to(np.array([0, 0, 1], f32), pos.shape).copy()
    npos = np.asarray(np.sum(nrm * pos, -1, dtype=f32))
    k0 = fma(nrm[:, 0], ray[:, 0], fma(nrm[:, 1], ray[:, 1], -nrm[:, 2]))
    nk = (nrm / np.minimum(k0, -K0_MIN)[:, None]).astype(f32)
    return _Pixels(iy, ix, pos, nrm, npos, ray, nk, center, view_dir, step_px, jit, n_steps, rot)
