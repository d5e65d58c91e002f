"""The NumPy twin of the compute passes: reconstruction, depth linearisation, HBAO
and both blurs.

Each function reads like the WGSL it checks (same names, same order of
operations) and works in float32 on the same G-buffer and noise texture the GPU
used, so GPU and twin can be compared pixel by pixel.  Vectorised over pixels;
loops only over directions and steps, as the shader does.

Data flow, as on the GPU: the HBAO centre pixel reads the G-buffer (background:
``is_background``, a normal of length < 1/2); :func:`linearize_depth` turns the
G-buffer into one view z per texel, 0 on background; the HBAO samples and both
blurs read that z and treat ``z == 0`` as background (docs/validation.md, "The twin").
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..params import (
    DEPTH_MIP_LEVELS,
    DEPTH_MIP_OFFSET,
    LAYER_PROBE_DELTA,
    LAYER_PROBE_STRIDE,
    blur_plan,
    crop_guard,
    guard_texels,
    hbao_constants,
    probe_settings,
    resolution_factor,
    shift_noise,
)
from ..settings import Settings

f32 = np.float32
HALF_PI = f32(np.pi / 2)


# ----------------------------------------------------------------- common.wgsl
def is_ortho(p) -> bool:
    """The ORTHO override constant of the shaders, from the Params record."""
    return bool(p["ortho"] > 0.5)


def view_z(p, d: np.ndarray, depth_encoding: str) -> np.ndarray:
    """View-space z (negative in front) from the stored depth d (depth.wgsl decode_view_z)."""
    d = d.astype(f32)
    if depth_encoding == "linear":
        return -d
    if is_ortho(p):
        return ((f32(2) * d - f32(1)) - p["p23"]) / p["p22"]
    return -p["p23"] / ((f32(2) * d - f32(1)) + p["p22"])


def view_pos(p, s, t, z) -> np.ndarray:
    """(..., 3) view positions from NDC (s, t) and view z (common.wgsl view_pos)."""
    scale = np.ones_like(z) if is_ortho(p) else -z
    x = (s + p["shift_x"]) * p["inv_p00"] * scale
    return np.stack([x, (t + p["shift_y"]) * p["inv_p11"] * scale, z], axis=-1).astype(f32)


def pixel_to_ndc(p, qx, qy):
    sh = p["texel_shift"]
    return (qx + sh) / p["width"] * f32(2) - f32(1), f32(1) - (qy + sh) / p["height"] * f32(2)


def is_background(g: np.ndarray) -> np.ndarray:
    """G-buffer texels (..., 4) whose normal is the clear value: dot(n, n) < 0.25."""
    return np.sum(g[..., :3] * g[..., :3], axis=-1) < f32(0.25)


# ----------------------------------------------------------------- linearize_depth.wgsl
def linearize_depth(gbuffer: np.ndarray, p, depth_encoding: str, layer: int = 1) -> np.ndarray:
    """(H, W) float32 view z of every texel, 0 on background (valid z is <= -near < 0).
    `layer` 2: where the peeled normal faces away from the camera (a back face,
    wgsl/gbuffer_peel.wgsl, which writes that view z itself) the texel holds -z > 0."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        z = view_z(p, gbuffer[..., 3], depth_encoding)
    if layer == 2:
        h, w = gbuffer.shape[:2]
        qx, qy = np.meshgrid(np.arange(w, dtype=f32) + f32(0.5), np.arange(h, dtype=f32) + f32(0.5))
        s, t = pixel_to_ndc(p, qx, qy)
        ray = view_pos(p, s, t, np.full((h, w), f32(-1)))
        if is_ortho(p):
            ray = np.broadcast_to(np.array([0, 0, -1], f32), ray.shape)
        z = np.where(np.sum(gbuffer[..., :3] * ray, -1, dtype=f32) > 0, -z, z)
    return np.where(is_background(gbuffer), f32(0), z).astype(f32)


def reconstruct(gbuffer: np.ndarray, p, depth_encoding: str) -> np.ndarray:
    """(H, W, 3) float32 view positions of every texel centre (NaN on background)."""
    h, w = gbuffer.shape[:2]
    qx, qy = np.meshgrid(np.arange(w, dtype=f32) + f32(0.5), np.arange(h, dtype=f32) + f32(0.5))
    s, t = pixel_to_ndc(p, qx, qy)
    pos = view_pos(p, s, t, view_z(p, gbuffer[..., 3], depth_encoding))
    pos[is_background(gbuffer)] = np.nan
    return pos


# ----------------------------------------------------------------- normals.wgsl
def _shifted(a: np.ndarray, dy: int, dx: int, fill) -> np.ndarray:
    """a[i + dy, j + dx] for every (i, j) (|dy|, |dx| <= 1), `fill` outside the image."""
    h, w = a.shape[:2]
    pad = ((1, 1), (1, 1)) + ((0, 0),) * (a.ndim - 2)
    return np.pad(a, pad, constant_values=fill)[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]


def _axis_diff(pos, zbuf, dy, dx):
    """normals.wgsl axis_diff over the whole image: (difference vectors, has one)."""
    za, zb = _shifted(zbuf, dy, dx, f32(0)), _shifted(zbuf, -dy, -dx, f32(0))
    pa, pb = _shifted(pos, dy, dx, f32(0)), _shifted(pos, -dy, -dx, f32(0))
    has_a, has_b = za != 0, zb != 0
    ahead = has_a & (~has_b | (np.abs(za - zbuf) <= np.abs(zb - zbuf)))
    d = np.where(ahead[..., None], pa - pos, np.where(has_b[..., None], pos - pb, f32(0)))
    return d.astype(f32), has_a | has_b


def derive_normals(zbuf: np.ndarray, p) -> np.ndarray:
    """(H, W, 3) float32 view normals from the full-resolution view z alone (zeros on
    background), as wgsl/normals.wgsl makes them: on each axis the difference to the
    neighbour nearer in z, the cross product of the two, facing the camera."""
    h, w = zbuf.shape
    qx, qy = np.meshgrid(np.arange(w, dtype=f32) + f32(0.5), np.arange(h, dtype=f32) + f32(0.5))
    s, t = pixel_to_ndc(p, qx, qy)
    pos = view_pos(p, s, t, zbuf)
    ray = np.broadcast_to(np.array([0, 0, -1], f32), pos.shape) if is_ortho(p) else pos
    dx, okx = _axis_diff(pos, zbuf, 0, 1)
    dy, oky = _axis_diff(pos, zbuf, 1, 0)
    m = np.cross(dy, dx).astype(f32)
    len2 = np.sum(m * m, -1, dtype=f32)
    with np.errstate(divide="ignore", invalid="ignore"):
        facing = (-ray / np.sqrt(np.sum(ray * ray, -1, dtype=f32))[..., None]).astype(f32)
        ok = np.asarray(okx & oky & (len2 > 0))
        n = np.where(ok[..., None], m / np.sqrt(len2)[..., None], facing).astype(f32)
    away = np.asarray(np.sum(n * ray, -1, dtype=f32) > 0)
    n = np.where(away[..., None], -n, n)
    return np.where((zbuf != 0)[..., None], n, f32(0)).astype(f32)


# ----------------------------------------------------------------- hbao.wgsl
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


# ----------------------------------------------------------------- depth_mips.wgsl
def depth_mips(zbuf: np.ndarray) -> list[np.ndarray]:
    """The view-z MIP chain (wgsl/depth_mips.wgsl, resources.DepthMips): level 0 the
    AO-resolution view z padded with zeros to a multiple of 2^DEPTH_MIP_LEVELS, level l
    texel i = level l - 1 texel 2i (so = level 0 texel i * 2^l)."""
    n = 2**DEPTH_MIP_LEVELS
    h, w = zbuf.shape
    level = np.zeros((-(-h // n) * n, -(-w // n) * n), f32)
    level[:h, :w] = zbuf
    out = [level]
    for _ in range(DEPTH_MIP_LEVELS):
        out.append(np.ascontiguousarray(out[-1][::2, ::2]))
    return out


def sample_texel(offx, offy, tx, ty, h: int, w: int):
    """wgsl/depth_mips_read.wgsl sample_texel: (row, column) of the level-0 texel the
    sample's depth stands for, and its level, from the sample's offset (offx, offy) to
    the pixel centre: l = floor(log2(max |offset|)) - DEPTH_MIP_OFFSET clamped to
    [0, DEPTH_MIP_LEVELS] (the exponent bits, as the shader reads them), texel
    (t >> l) << l.  Texels outside the image are clamped first (never used)."""
    a = np.maximum(np.abs(offx), np.abs(offy)).astype(f32)
    e = ((a.view(np.uint32) >> 23) & 0xFF).astype(np.int64) - 127
    lvl = np.clip(e - DEPTH_MIP_OFFSET, 0, DEPTH_MIP_LEVELS)
    iy = (np.clip(ty, 0, h - 1).astype(np.int64) >> lvl) << lvl
    ix = (np.clip(tx, 0, w - 1).astype(np.int64) >> lvl) << lvl
    return iy, ix, lvl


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


def march_hbao(ctx, px, dir_px):
    """hbao.wgsl march_hbao: sum of W(r) (sin h_i - sin h_(i-1)) along one direction; with
    SNAP each sample's sine relative to the face plane's along its ray, the horizon
    relative to the tangent's."""
    p, c = ctx.p, ctx.c
    sin_h, sin_t = tangent_sines(p, px, dir_px)
    h = (sin_h - sin_t).astype(f32) if c["SNAP"] else sin_h
    ao = np.zeros(len(px.pos), f32)
    for st in _steps(ctx, px, dir_px):
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            x = (st.dist2 * p["inv_r2"]).astype(f32)  # (r / R)^2
            used = st.use & (st.dist2 > 0) & (x < 1)  # not the centre texel, inside R
            # one layer (two march sectors); SNAP: d.z / |d| - plane_sine over one division
            len_d = np.sqrt(st.dist2)
            e = (st.d[:, 2] / len_d).astype(f32)
            if c["SNAP"]:
                t = plane_dir(px, st.ray, is_ortho(p))
                len_t = np.sqrt(dot3(t))
                e = (fma(st.d[:, 2], len_t, -(t[:, 2] * len_d).astype(f32)) / (len_d * len_t).astype(f32)).astype(f32)
            rise = used & (e > h)
            w = (f32(1) - x) if c["ATTENUATION"] else np.ones_like(x)
            ao = np.where(rise, fma(w, (e - h).astype(f32), ao), ao).astype(f32)
            h = np.where(rise, e, h).astype(f32)
    return ao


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


def _line_of(p, st, r2, off):
    """hbao.wgsl line_of."""
    back = np.broadcast_to(np.array([0, 0, -1], f32), st.ray.shape) if is_ortho(p) else st.ray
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
        # hbao.wgsl: layer 1's extent (to its back face, THIN R before a front face, else LONE R)
        front2 = st.z2 < 0
        t2 = (st.z + np.abs(st.z2)).astype(f32)
        thin = (f32(c["THIN"]) * radius).astype(f32)
        lone = (f32(c["LONE"]) * radius).astype(f32)
        depth = np.where(st.z2 > 0, t2, np.where(front2, thin, lone)).astype(f32)
        for bits, w in (
            segment_bins(ctx, ln, f32(0), depth, k, use),
            segment_bins(ctx, ln, t2, fma(f32(c["DEEP"]), radius, t2), k, use & front2),
        ):
            ao = fma(w, np.bitwise_count(bits & ~mask).astype(f32), ao)
            mask = (mask | bits).astype(np.uint32)
    return np.where(is_open, (ao * (f32(1) - sin_h0)).astype(f32) / f32(SECTORS), f32(0)).astype(f32)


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


def for_image(settings: Settings, gbuffer: np.ndarray) -> Settings:
    """`settings` with resolution 'auto' resolved for the full-resolution G-buffer's
    image size, as the renderer resolves it (Settings.for_size)."""
    return settings.for_size(gbuffer.shape[1], gbuffer.shape[0])


def at_ao_resolution(gbuffer: np.ndarray, settings: Settings) -> np.ndarray:
    """The G-buffer texels the AO is marched on (downsample.wgsl, and hbao.wgsl's
    normal read): texel f*i of every f x f block, f the resolution factor."""
    f = resolution_factor(for_image(settings, gbuffer))
    return gbuffer if f == 1 else gbuffer[::f, ::f]


def layer2_at_ao_resolution(gbuffer2: np.ndarray, gbuffer: np.ndarray, settings: Settings) -> np.ndarray:
    """Layer 2's G-buffer texels the AO is marched on: the peel's own (AOResult.gbuffer2 of
    a mesh render, rasterised at the AO resolution: PeelPass) as they are; a full-resolution
    one (a layer 2 given to ao_from_gbuffer) through the same texel of each block as
    layer 1 (downsample.wgsl, DownsamplePass).  Told apart by size: the two coincide only
    where the AO resolution is the full one (f = 1, or a 1 x 1 image)."""
    low = at_ao_resolution(gbuffer, settings)
    return gbuffer2 if gbuffer2.shape[:2] == low.shape[:2] else at_ao_resolution(gbuffer2, settings)


def peel_violations(z1: np.ndarray, z2: np.ndarray, separation: float, tol: float = 0.0) -> np.ndarray:
    """The texels (bool (H, W)) that break the peel's invariant (wgsl/gbuffer_peel.wgsl):
    every layer-2 texel is background (0) or at least `separation` behind layer 1 at
    that pixel (z2 <= z1 - separation, view z negative), and layer 2 is empty where
    layer 1 is.  Below full resolution the peel's texels are the AO resolution's: give
    layer 1 there (at_ao_resolution), the texels it compared with.  `tol`: view units
    allowed for the depth decode of both layers (the shader compares the exact fragment
    z with layer 1's decoded z)."""
    has2 = z2 != 0
    return (has2 & (z1 == 0)) | (has2 & (z1 != 0) & (z2 > z1 - f32(separation) + f32(tol)))


def hbao(
    gbuffer: np.ndarray, noise: np.ndarray, p, settings: Settings, gbuffer2: np.ndarray | None = None
) -> np.ndarray:
    """Raw AO at the AO resolution, float32 in [0, 1], from the full G-buffer (H, W, 4),
    the noise texture (N, N, 4) and the Params record of the AO resolution
    (params.gpu_constants with the resolution factor), as wgsl/hbao.wgsl computes it.
    Settings.layers = 2 takes the GPU's layer-2 G-buffer `gbuffer2` too, the peel's or a
    given one (layer2_at_ao_resolution; the twin does not rasterise: check it with
    peel_violations)."""
    if settings.layers == "auto":
        raise ValueError("the twin marches a resolved layer count: settings.replace(layers=AOResult.layers)")
    settings = for_image(settings, gbuffer)
    if (settings.layers == 2) != (gbuffer2 is not None):
        raise ValueError(f"settings.layers={settings.layers} needs gbuffer2 exactly when layers is 2")
    gbuffer_full, gbuffer = gbuffer, at_ao_resolution(gbuffer, settings)
    c = hbao_constants(settings, noise.shape[0])
    zbuf = linearize_depth(gbuffer, p, settings.depth_encoding)
    px = marching_pixels(gbuffer, zbuf, noise, p, c)
    g2 = None if gbuffer2 is None else layer2_at_ao_resolution(gbuffer2, gbuffer_full, settings)
    zbuf2 = None if g2 is None else linearize_depth(g2, p, settings.depth_encoding, layer=2)
    ctx = _Ctx(zbuf, p, c, zbuf2, depth_mips(zbuf) if c.get("DEPTH_MIPS") else None)
    dirs = c["DIRECTIONS"]
    groups = f32(dirs // 4)
    total = np.zeros(len(px.iy), f32)
    wsum = np.zeros(len(px.iy), f32)
    # slice 2m at (m + rot) * 90deg / groups, slice 2m + 1 a quarter turn on; one
    # rotation per group (hbao.wgsl main)
    tc, ts = np.cos(HALF_PI / groups).astype(f32), np.sin(HALF_PI / groups).astype(f32)
    a0 = (HALF_PI * px.rot / groups).astype(f32)
    dx, dy = np.cos(a0).astype(f32), np.sin(a0).astype(f32)
    for k in range(dirs // 2):
        dir_px = np.stack([dx, dy] if k % 2 == 0 else [-dy, dx], axis=-1).astype(f32)
        if k % 2 == 1:
            dx, dy = (dx * tc - dy * ts).astype(f32), (dx * ts + dy * tc).astype(f32)
        if c["ESTIMATOR"] == 0:
            march = march_sectors if zbuf2 is not None else march_hbao
            total += march(ctx, px, dir_px)
            total += march(ctx, px, -dir_px)
        else:
            arc, jac = gtao_slice(ctx, px, dir_px)
            total += arc
            wsum += jac
    if c["ESTIMATOR"] == 0:
        ao = f32(1) - p["strength"] * total / (f32(dirs) * (f32(1) - p["sin_bias"]))
    else:
        ao = f32(1) - p["strength"] * (f32(1) - total / wsum)
    out = np.ones(gbuffer.shape[:2], f32)
    out[px.iy, px.ix] = np.clip(ao, 0, 1)
    return out


# ----------------------------------------------------------------- layer_probe.wgsl
def layer_share(gbuffer: np.ndarray, gbuffer2: np.ndarray, noise: np.ndarray, p, settings: Settings) -> float:
    """Settings.layers = 'auto': the share of surface AO texels that the probe march
    (params.probe_settings) with two layers makes darker than with one by more than
    params.LAYER_PROBE_DELTA (LayerProbePass, wgsl/layer_probe.wgsl), over every
    params.LAYER_PROBE_STRIDE-th AO texel along each axis (the probe march has no noise,
    so those texels' AO is that of a march over every texel)."""
    probe = probe_settings(settings)
    one = hbao(gbuffer, noise, p, probe, np.zeros_like(gbuffer2))  # LAYER2_EMPTY: sectors, no layer 2
    two = hbao(gbuffer, noise, p, probe, gbuffer2)
    surface = linearize_depth(at_ao_resolution(gbuffer, settings), p, settings.depth_encoding) != 0
    k = LAYER_PROBE_STRIDE
    surface, changed = surface[::k, ::k], (one - two)[::k, ::k] > f32(LAYER_PROBE_DELTA)
    return float(np.mean(changed[surface])) if surface.any() else 0.0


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


def run(gbuffer: np.ndarray, noise: np.ndarray, p, settings: Settings, gbuffer2=None) -> tuple[np.ndarray, np.ndarray]:
    """(raw AO at the AO resolution, final full-resolution AO) from a G-buffer (and the
    layer-2 one with Settings.layers = 2), as the GPU passes compute them."""
    settings = for_image(settings, gbuffer)
    raw = hbao(gbuffer, noise, p, settings, gbuffer2)
    out = blur(raw, gbuffer, p, settings)
    if resolution_factor(settings) > 1:
        out = upsample(out, gbuffer, p, settings)
    return raw, out


def run_guarded(
    gbuffer: np.ndarray, noise: np.ndarray, p, settings: Settings, guard: int, gbuffer2=None
) -> tuple[np.ndarray, np.ndarray]:
    """`run` under a guard band (Settings.guard_band), as Renderer.render does it: on the
    G-buffer(s) padded by `guard` pixels per side (AOResult.padded, AOResult.guard_px)
    with `p` of the padded frame (params.gpu_constants of camera.padded_camera's
    projection and size), the noise rolled so the image keeps its own, then cropped
    back to the image: (raw AO at the AO resolution, final AO), both of the image only."""
    raw, out = run(gbuffer, shift_noise(noise, guard_texels(guard, settings)), p, settings, gbuffer2)
    return crop_guard(raw, guard_texels(guard, settings)), crop_guard(out, guard)
